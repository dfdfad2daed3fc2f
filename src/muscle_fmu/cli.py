"""The `muscle-fmu` command: simulate, reference, build, validate."""
from __future__ import annotations

import argparse
import sys

from .equations import ModelError


def _settings(pairs: list[str]) -> dict[str, float]:
    out = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep:
            raise ModelError(f"--set expects NAME=VALUE, got '{pair}'")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise ModelError(f"--set {name}: '{value}' is not a number") from None
    return out


def cmd_simulate(args) -> int:
    from . import paper_scheme, plots, protocols, reference
    from .summary import format_summary, summarize

    proto = protocols.get(args.protocol)
    extra = _settings(args.set)
    p = proto.params(extra)
    settings = {**proto.settings, **extra}
    t_stop = args.stop_time or proto.stop_time
    if args.fmu:
        from .fmu_run import simulate_fmu
        trace = simulate_fmu(args.fmu, settings, t_stop, v_ext_steps=proto.v_ext)
        source = f"FMU {args.fmu}"
    elif args.scheme == "paper":
        trace, source = paper_scheme.simulate(settings, t_stop, v_ext_steps=proto.v_ext), "paper scheme"
    else:
        trace, source = reference.simulate(settings, t_stop, v_ext_steps=proto.v_ext), "reference model"
    print(f"{proto.name} ({source}): {proto.description}")
    print(format_summary(summarize(trace, p)))
    if args.out:
        trace.write_csv(args.out, f"protocol {proto.name} via {source}; extra settings {extra or 'none'}")
        print(f"wrote {args.out}")
    if args.plot:
        plots.plot_stages(trace, args.plot, f"{proto.name} ({source})")
        print(f"wrote {args.plot}")
    return 0


def cmd_reference(args) -> int:
    from .reference_files import write_all
    for path in write_all():
        print(f"wrote {path}")
    return 0


def cmd_build(args) -> int:
    from .build import build
    print(f"wrote {build(args.out)}")
    return 0


def cmd_validate(args) -> int:
    from .validate import main as validate_main
    return validate_main(args.fmu, args.protocol)


def cmd_demo(args) -> int:
    from .demo import main as demo_main
    return demo_main(args.out)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="muscle-fmu", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="run one protocol and summarise it")
    s.add_argument("--protocol", default="tetanus", help="name in validation/protocols.toml")
    s.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter or input (repeatable)")
    s.add_argument("--scheme", choices=["reference", "paper"], default="reference",
                   help="converged reference solver or the paper's fixed-step scheme")
    s.add_argument("--fmu", help="run this FMU (Co-Simulation via fmpy) instead of the Python model")
    s.add_argument("--stop-time", type=float, help="override the protocol's stop time [s]")
    s.add_argument("--out", help="write the trace as CSV")
    s.add_argument("--plot", help="write a PNG of the three stages")
    s.set_defaults(func=cmd_simulate)

    r = sub.add_parser("reference", help="regenerate validation/reference/*.csv")
    r.set_defaults(func=cmd_reference)

    b = sub.add_parser("build", help="build build/muscle.fmu from fmu_src/ and the variable table")
    b.add_argument("--out", default=None, help="FMU path (default build/muscle.fmu)")
    b.set_defaults(func=cmd_build)

    v = sub.add_parser("validate", help="run every protocol through the FMU (fmpy) against the references")
    v.add_argument("--fmu", default=None, help="FMU to check (default: build it)")
    v.add_argument("--protocol", action="append", help="only these protocols")
    v.set_defaults(func=cmd_validate)

    d = sub.add_parser("demo", help="build the FMU and run the paper's Fig. 7 protocols through it")
    d.add_argument("--out", default="docs/fig7.png", help="figure to write")
    d.set_defaults(func=cmd_demo)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except ModelError as e:
        print(f"muscle-fmu: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
