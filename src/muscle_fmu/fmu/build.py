"""`muscle-fmu build`: fmu_src/ + the variable table -> build/muscle.fmu (FMI 2.0),
build/muscle_fmi3.fmu (FMI 3.0) and, beside them, build/muscle_batch.so.

Steps: regenerate fmu_src/variables.{h,c}; hash the table and every source
into the GUID; compile one shared library per platform (only when an input
changed): linux64 with gcc, win64 with the mingw-w64 cross compiler when it is
installed; write modelDescription.xml and documentation/index.html; zip. The two FMUs
share the model core and the instance layer (instance.c); each has its own glue (fmi2.c,
fmi3.c) and one GUID (instantiation token) covers both. Every
output goes through files.py (a unique temporary name, then an atomic rename, and
nothing written when the bytes are unchanged), and builds in one checkout hold
build/.build.lock, so concurrent builds never interleave and a reader gets the
old file or the new one. The batch library (the same model core with fmu_src/batch.c instead
of the FMI glue: one call runs a whole trial) is what fits and sweeps use.
"""
from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
import uuid
from dataclasses import dataclass
from pathlib import Path

import fmpy

from muscle_fmu import files as io
from muscle_fmu.fmu import codegen, docs_html, fmi3_description, model_description
from muscle_fmu.model.equations import ModelError
from muscle_fmu.model.protocols import project_root

WARNINGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]


@dataclass(frozen=True)
class Platform:
    name: str            # FMI binaries/ folder
    compiler: str
    suffix: str
    flags: tuple[str, ...]

    def available(self) -> bool:
        return shutil.which(self.compiler) is not None


PLATFORMS = {
    # only the fmi2 symbols are exported: hidden visibility on Linux, dllexport on Windows
    "linux64": Platform("linux64", "gcc", ".so", (*WARNINGS, "-fPIC", "-fvisibility=hidden", "-shared")),
    "win64": Platform("win64", "x86_64-w64-mingw32-gcc", ".dll", (*WARNINGS, "-shared")),
}
DEFAULT_PLATFORMS = ("linux64", "win64")


ICON = Path(__file__).with_name("model.png")     # the FMU's icon (make_icon.py draws it)


def fmi_headers() -> Path:
    """FMI 2.0 headers shipped with fmpy (not copied into this project)."""
    return Path(fmpy.__file__).parent / "c-code"


BATCH_SOURCES = ("batch.c", "batch.h")   # the batch entry: its own library, not the FMUs'
GLUE = {"2.0": "fmi2.c", "3.0": "fmi3.c"}  # each FMI version's glue: its FMU's library only
INSTANCE_SOURCES = ("instance.c", "instance.h", "snapshot.c", "directional.c")   # the FMUs', not the batch's
BATCH_LIBRARY = "muscle_batch"
FMI3_FMU = "muscle_fmi3.fmu"


def _all(src: Path) -> list[Path]:
    return sorted(src.glob("*.c")) + sorted(src.glob("*.h"))


def sources(src: Path, fmi: str = "2.0") -> list[Path]:
    """An FMU's sources: the model core, the instance layer and its version's FMI glue."""
    other = set(GLUE.values()) - {GLUE[fmi]}
    return [f for f in _all(src) if f.name not in BATCH_SOURCES and f.name not in other]


def batch_sources(src: Path) -> list[Path]:
    """The batch library's sources: the same model core and the batch entry."""
    return [f for f in _all(src) if f.name not in (*GLUE.values(), *INSTANCE_SOURCES)]


def fmu_sources(src: Path) -> list[Path]:
    """Everything either FMU is built from (what the one GUID covers)."""
    return [f for f in _all(src) if f.name not in BATCH_SOURCES]


def guid_for(files: list[Path]) -> str:
    """Changes whenever the variable table (in variables.c/h), any source or either model
    description changes."""
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    h.update(model_description.text("{}", [f.name for f in files]).encode())
    h.update(fmi3_description.text("{}").encode())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=4)) + "}"


def compile_library(platform: Platform, files: list[Path], gen: Path, out: Path) -> None:
    """Compile to a temporary name and rename: a failed or concurrent compile never leaves
    a half-written library."""
    c_files = [str(f) for f in files if f.suffix == ".c"]
    with io.replacing(out) as tmp:
        folders = [f"-I{d}" for d in dict.fromkeys(f.parent for f in files)]
        cmd = [platform.compiler, *platform.flags, *folders, f"-I{gen}", f"-I{fmi_headers()}",
               "-o", str(tmp), *c_files, "-lm"]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise ModelError(f"compiling the FMU for {platform.name} failed:\n{' '.join(cmd)}\n{done.stderr}")


def select_platforms(names: list[str] | None) -> list[Platform]:
    """The named platforms (each compiler must be there), or by default linux64 and,
    when its cross compiler is installed, win64 (saying so in one line when it is not)."""
    if names is None:
        chosen = [PLATFORMS[n] for n in DEFAULT_PLATFORMS]
        for p in chosen:
            if not p.available():
                print(f"muscle-fmu build: {p.compiler} not found: building without binaries/{p.name} "
                      f"(Debian package mingw-w64)", file=sys.stderr)
        return [p for p in chosen if p.available()]
    unknown = [n for n in names if n not in PLATFORMS]
    if unknown or not names:
        raise ModelError(f"--platform {','.join(names)}: expected a comma-separated list of "
                         f"{', '.join(PLATFORMS)}")
    missing = [PLATFORMS[n] for n in names if not PLATFORMS[n].available()]
    if missing:
        raise ModelError(f"--platform {missing[0].name}: compiler {missing[0].compiler} not found")
    return [PLATFORMS[n] for n in names]


def library(platform: Platform, files: list[Path], gen: Path, guid: str,
            name: str = model_description.MODEL_IDENTIFIER, folder: str | None = None) -> Path:
    """The platform's shared library (in gen/folder, by default gen/<platform>), recompiled
    only when the GUID (table or sources) changed."""
    lib = gen / (folder or platform.name) / f"{name}{platform.suffix}"
    stamp = lib.with_suffix(".guid")
    lib.parent.mkdir(parents=True, exist_ok=True)
    if not lib.exists() or not stamp.exists() or stamp.read_text() != guid:
        compile_library(platform, files, gen, lib)
        io.write_text(stamp, guid)
    return lib


def build(out: str | Path | None = None, platforms: list[str] | None = None) -> Path:
    root = project_root()
    out = Path(out) if out else root / "build" / "muscle.fmu"
    chosen = select_platforms(platforms)
    with io.build_lock(root / "build"):
        _build(root, out, chosen)
    return out


def _build(root: Path, out: Path, chosen: list[Platform]) -> None:
    src, gen = root / "fmu_src", root / "build" / "gen"
    gen.mkdir(parents=True, exist_ok=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    codegen.write(src)
    guid = guid_for(fmu_sources(src))
    io.write_text(gen / "guid.h", f'/* Generated by muscle-fmu build. */\n#define MODEL_GUID "{guid}"\n')
    shared = {"model.png": ICON.read_bytes(), "sources/guid.h": (gen / "guid.h").read_bytes(),
              **docs_html.members(root)}
    files = sources(src, "2.0")
    names = [f.name for f in files if f.suffix == ".c"]
    members = {"modelDescription.xml": model_description.text(guid, names).encode(), **shared}
    members.update({f"binaries/{p.name}/{lib.name}": lib.read_bytes()
                    for p, lib in ((p, library(p, files, gen, guid)) for p in chosen)})
    members.update({f"sources/{f.name}": f.read_bytes() for f in files})
    io.write_bytes(out, io.zip_bytes(members))
    io.write_bytes(fmi3_beside(out), io.zip_bytes(_fmi3_members(src, gen, guid, chosen, shared)))
    batch = library(PLATFORMS["linux64"], batch_sources(src), gen, guid_for(batch_sources(src)), BATCH_LIBRARY)
    # by rename, never in place: a process that has the old library loaded keeps its mapping
    # of the old file (overwriting a loaded shared library crashes that process)
    io.write_bytes(batch_library_beside(out), batch.read_bytes())


def _fmi3_members(src: Path, gen: Path, guid: str, chosen: list[Platform], shared: dict) -> dict:
    files = sources(src, "3.0")
    names = [f.name for f in files if f.suffix == ".c"]
    members = {"modelDescription.xml": fmi3_description.text(guid).encode(), **shared,
               "sources/buildDescription.xml": fmi3_description.build_description(names).encode()}
    for p in chosen:
        folder = fmi3_description.BINARY_FOLDERS[p.name]
        lib = library(p, files, gen, guid, folder=f"fmi3/{folder}")
        members[f"binaries/{folder}/{lib.name}"] = lib.read_bytes()
    members.update({f"sources/{f.name}": f.read_bytes() for f in files})
    return members


def fmi3_beside(fmu: Path) -> Path:
    """The FMI 3.0 FMU built with an FMI 2.0 one: muscle.fmu -> muscle_fmi3.fmu beside it."""
    return Path(fmu).with_name(f"{Path(fmu).stem}_fmi3.fmu")


def batch_library_beside(fmu: Path) -> Path:
    """Where the batch library of an FMU lives: next to it (build/, or the package's data/)."""
    return Path(fmu).with_name(f"{BATCH_LIBRARY}{PLATFORMS['linux64'].suffix}")


if __name__ == "__main__":
    print(build(sys.argv[1] if len(sys.argv) > 1 else None))
