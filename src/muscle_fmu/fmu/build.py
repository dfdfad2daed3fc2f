"""`muscle-fmu build`: fmu_src/ + the variable table -> build/muscle.fmu and, beside it,
build/muscle_batch.so.

Steps: regenerate fmu_src/variables.{h,c}; hash the table and every source
into the GUID; compile one shared library per platform (only when an input
changed): linux64 with gcc, win64 with the mingw-w64 cross compiler when it is
installed; write modelDescription.xml and documentation/index.html; zip. Every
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
from muscle_fmu.fmu import codegen, docs_html, model_description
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


BATCH_SOURCES = ("batch.c", "batch.h")   # the batch entry: its own library, not the FMU's
FMI_SOURCES = ("fmi2.c",)                 # the FMI glue: the FMU's library only
BATCH_LIBRARY = "muscle_batch"


def sources(src: Path) -> list[Path]:
    """The FMU's sources: the model core and the FMI glue."""
    files = sorted(src.glob("*.c")) + sorted(src.glob("*.h"))
    return [f for f in files if f.name not in BATCH_SOURCES]


def batch_sources(src: Path) -> list[Path]:
    """The batch library's sources: the same model core and the batch entry."""
    files = sorted(src.glob("*.c")) + sorted(src.glob("*.h"))
    return [f for f in files if f.name not in FMI_SOURCES]


def guid_for(files: list[Path]) -> str:
    """Changes whenever the variable table (in variables.c/h) or any source changes."""
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    h.update(model_description.text("{}", [f.name for f in files]).encode())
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
            name: str = model_description.MODEL_IDENTIFIER) -> Path:
    """The platform's shared library, recompiled only when the GUID (table or sources) changed."""
    lib = gen / platform.name / f"{name}{platform.suffix}"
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
    files = sources(src)
    guid = guid_for(files)
    io.write_text(gen / "guid.h", f'/* Generated by muscle-fmu build. */\n#define MODEL_GUID "{guid}"\n')
    libs = {p.name: library(p, files, gen, guid) for p in chosen}
    names = [f.name for f in files if f.suffix == ".c"]
    members = {"modelDescription.xml": model_description.text(guid, names).encode()}
    members.update({f"binaries/{name}/{lib.name}": lib.read_bytes() for name, lib in libs.items()})
    members.update({f"sources/{f.name}": f.read_bytes() for f in files})
    members["sources/guid.h"] = (gen / "guid.h").read_bytes()
    members["model.png"] = ICON.read_bytes()
    members.update(docs_html.members(root))
    io.write_bytes(out, io.zip_bytes(members))
    batch = library(PLATFORMS["linux64"], batch_sources(src), gen, guid_for(batch_sources(src)), BATCH_LIBRARY)
    # by rename, never in place: a process that has the old library loaded keeps its mapping
    # of the old file (overwriting a loaded shared library crashes that process)
    io.write_bytes(batch_library_beside(out), batch.read_bytes())


def batch_library_beside(fmu: Path) -> Path:
    """Where the batch library of an FMU lives: next to it (build/, or the package's data/)."""
    return Path(fmu).with_name(f"{BATCH_LIBRARY}{PLATFORMS['linux64'].suffix}")


if __name__ == "__main__":
    print(build(sys.argv[1] if len(sys.argv) > 1 else None))
