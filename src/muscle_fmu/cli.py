"""The `muscle-fmu` command: simulate, reference, build, path, validate, identify, sweep,
sensitivity, demo."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from muscle_fmu import files, stopping
from muscle_fmu.model.equations import ModelError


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


def _columns(text: str | None) -> dict[str, str]:
    out = {}
    for pair in (text or "").split(","):
        if pair.strip():
            key, sep, name = pair.partition("=")
            if not sep:
                raise ModelError(f"--columns expects KEY=NAME[,KEY=NAME...], got '{pair}'")
            out[key.strip()] = name.strip()
    return out


def _names(text: str | None) -> list[str]:
    return [n.strip() for n in (text or "").split(",") if n.strip()]


def _off_on_auto(parser, flag: str, help: str, extra: tuple[str, ...] = ()) -> None:
    """An optional stage's choice: off (the default, the paper's model), on, or auto (also when the
    flag is given alone); `extra` adds a stage's own further choices."""
    parser.add_argument(flag, nargs="?", const="auto", default="off", choices=["off", "on", "auto", *extra],
                        help=help)


def _bounds(pairs: list[str]) -> dict[str, tuple[float, float]]:
    out = {}
    for pair in pairs:
        name, sep, rng = pair.partition("=")
        lo, sep2, hi = rng.partition(":")
        try:
            out[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise ModelError(f"--bounds expects NAME=LOW:HIGH, got '{pair}'") from None
        if not (sep and sep2):
            raise ModelError(f"--bounds expects NAME=LOW:HIGH, got '{pair}'")
    return out


def cmd_simulate(args) -> int:
    from muscle_fmu.model import paper_scheme
    from muscle_fmu.fit import param_files
    from muscle_fmu import plots
    from muscle_fmu.model import protocols, reference
    from muscle_fmu.model.summary import format_summary, summarize

    proto = protocols.get(args.protocol)
    extra = {**(param_files.read(args.params) if args.params else {}), **_settings(args.set)}
    p = proto.params(extra)
    settings = {**proto.settings, **extra}
    t_stop = args.stop_time or proto.stop_time
    if args.fmu:
        from muscle_fmu.fmu.run import simulate_fmu
        trace = simulate_fmu(args.fmu, settings, t_stop, v_ext_steps=proto.v_ext, length=proto.length)
        source = f"FMU {args.fmu}"
    elif args.scheme == "paper":
        trace = paper_scheme.simulate(settings, t_stop, v_ext_steps=proto.v_ext, length=proto.length)
        source = "paper scheme"
    else:
        trace = reference.simulate(settings, t_stop, v_ext_steps=proto.v_ext, length=proto.length)
        source = "reference model"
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
    from muscle_fmu.model.reference_files import write_all
    for path in write_all():
        print(f"wrote {path}")
    return 0


def cmd_build(args) -> int:
    from muscle_fmu.fmu.build import build, fmi3_beside
    from muscle_fmu.control.systems import build_system
    fmu = build(args.out, _names(args.platform) if args.platform else None)
    print(f"wrote {fmu}")
    print(f"wrote {fmi3_beside(fmu)}")
    from muscle_fmu.bodies.actuator import build_actuator
    for path in [*build_system(fmu.parent, fmu), *build_actuator(fmu.parent, fmu)]:
        print(f"wrote {path}")
    return 0


def cmd_path(args) -> int:
    from muscle_fmu.fmu.installed import fmu_path
    print(fmu_path())
    return 0


def cmd_validate(args) -> int:
    from muscle_fmu.fmu.validate import CS_STEPS, main as validate_main
    steps = [float(s) for s in _names(args.steps)] if args.steps else CS_STEPS
    return validate_main(args.fmu, args.protocol, steps)


def cmd_identify(args) -> int:
    from muscle_fmu.fit import report as fit_report, identify, trials, warm
    from muscle_fmu.fmu.build import build

    outs = fit_report.check_outputs(args.out or [])
    if args.group_by and not args.each:
        raise ModelError("--group-by goes with --each: one fit per group, in --out-dir")
    if args.each and args.warm_start:
        raise ModelError("--warm-start goes with a joint fit: --each fits every recording on its own")
    start = warm.read(args.warm_start) if args.warm_start else None     # before the trials: fail fast
    if args.each and (outs or args.plot):
        raise ModelError("--each writes one FIT.json per recording into --out-dir; --out and --plot "
                         "are for a joint fit")
    loaded = [trials.load(path, _columns(args.columns)) for path in args.trials]
    fitted, base = _names(args.fit), _settings(args.set)
    auto = "auto" in fitted
    fitted = [n for n in fitted if n != "auto"]
    notes, held = [], []
    if auto or not fitted:        # the default set and what the trials determine, less what --set holds
        chosen, held, notes = identify.default_fitted(loaded, base)
        fitted = chosen + [n for n in fitted if n not in chosen]
        held = [n for n in held if n not in fitted]    # named in --fit: fitted after all
    search, search_notes = identify.search_defaults(loaded, {
        "baseline": args.baseline, "weights": args.weights, "starts": args.starts, "screen": args.screen,
        "ding": False if args.no_baseline else None})
    config = identify.FitConfig(
        fitted=fitted, per_trial=_names(args.per_trial), auto=auto,
        bounds=_bounds(args.bounds), base=base, dt=args.dt, budget=args.budget, method=args.method,
        rtol=args.rtol, workers=args.workers, scheduler=args.scheduler,
        fatigue=args.fatigue, activation=args.activation, buffer=args.buffer,
        slow_buffer=args.slow_buffer, potentiation=args.potentiation, progress=not args.quiet,
        offset_margin=args.offset_margin, work_weight=args.work_weight,
        warm=start,
        notes=notes + search_notes, at_resolution=held, **search)
    if args.each:
        return _identify_each(loaded, args.fmu or build(), config, Path(args.out_dir), args.group_by)
    fmu = args.fmu or build()
    try:
        result = identify.identify(loaded, fmu, config)
    except stopping.Stopped as e:
        _write_partial(e, outs)
        raise
    print(fit_report.table(result, loaded))
    written = fit_report.write(result, loaded, outs)
    if args.plot:
        fit_report.plot(result, loaded, Path(args.plot))
        written.append(Path(args.plot))
    for p in written:
        print(f"wrote {p}")
    if result.verdict.status == "failed":
        print(f"muscle-fmu identify: fit failed: {result.verdict.reason}"
              + ("; no SSV written" if any(p.suffix == ".ssv" for p in outs) else ""), file=sys.stderr)
        return 3
    return 0


def _write_partial(stop: stopping.Stopped, outs: list[Path]) -> None:
    """A fit stopped by a signal: its best point so far, whole, as FIT.partial.json beside each
    JSON output (the outputs themselves stay as they were)."""
    import json
    import time

    from muscle_fmu.fit import watch
    w = watch.current()
    doc = watch.partial_json(f"stopped by {stop.name}", time.perf_counter() - w.t0)
    if doc is None:
        return
    for p in outs:
        if p.suffix == ".json":
            partial = p.with_suffix(".partial.json")
            files.write_text(partial, json.dumps(doc, indent=1) + "\n")
            print(f"wrote {partial} (the best point so far, cost {doc['cost']:.4g} N^2)", file=sys.stderr)


def cmd_predict(args) -> int:
    import json

    from muscle_fmu.fit import identify, param_files, predict, trials
    from muscle_fmu.fmu.build import build

    out = Path(args.out) if args.out else None
    if out and out.suffix not in (".json", ".csv"):
        raise ModelError(f"--out {out}: expected a .json or .csv file name")
    parameters = param_files.read(args.fit)
    loaded = [trials.load(path, _columns(args.columns)) for path in args.trials]
    given = {**param_files.settings(args.fit), **_settings(args.set)}    # the fit's inputs, then --set
    baseline = identify.search_defaults(loaded, {"baseline": args.baseline})[0]["baseline"]   # as identify's
    preds = predict.predict(parameters, loaded, args.fmu or build(), given, args.dt,
                            baseline, args.offset_margin, param_files.ding_parameters(args.fit),
                            param_files.step_taus(args.fit))
    print(predict.table(preds))
    if out:
        files.write_text(out, predict.summary_csv(preds) if out.suffix == ".csv" else
                         json.dumps({"fit": str(args.fit), "trials": [p.as_json() for p in preds]}, indent=1) + "\n")
        print(f"wrote {out}")
    if args.plot:
        for path in predict.plot(preds, Path(args.plot)):
            print(f"wrote {path}")
    return 0


def _identify_each(loaded, fmu, config, out_dir: Path, key: str | None) -> int:
    from muscle_fmu.fit import identify, report as fit_report, trials

    groups = trials.group_by(loaded, key)
    results = identify.identify_each([members for _, members in groups], fmu, config)
    out_dir.mkdir(parents=True, exist_ok=True)
    for (name, members), res in zip(groups, results):
        if isinstance(res, str):
            print(f"{name}: not fitted: {res}")
            continue
        path = out_dir / f"{name}.json"
        fit_report.write(res, members, [path])
        failed = f" FIT FAILED: {res.verdict.reason}" if res.verdict.status == "failed" else ""
        r2 = ", ".join(f"{r:.4f}" for r in res.r2)
        print(f"{name}: {len(members)} trial{'s' if len(members) > 1 else ''}, R2 {r2} -> {path}{failed}")
    summary = out_dir / "summary.csv"
    files.write_text(summary, fit_report.summary_csv(groups, results))
    print(f"wrote {summary}")
    bad = [r for r in results if isinstance(r, str) or r.verdict.status == "failed"]
    return 0 if not bad else 1


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{n}: expected 1 or more")
    return n


def cmd_sweep(args) -> int:
    from muscle_fmu import sweep
    from muscle_fmu.fit import param_files
    from muscle_fmu.fmu.build import build
    from muscle_fmu.model import protocols

    proto = protocols.get(args.protocol)
    spec = sweep.make_spec(args.grid, args.random, args.samples, args.seed)   # checked before any run
    out = Path(args.out)
    if out.suffix != ".csv":
        raise ModelError(f"--out {out}: expected a .csv file name")
    params = param_files.read(args.params) if args.params else {}
    settings, results = sweep.sweep(proto, spec, args.fmu or build(), params, args.workers, args.scheduler,
                                    progress=not args.quiet)
    files.write_text(out, sweep.csv_text(spec, settings, results))
    failed = sum(isinstance(r, str) for r in results)
    print(f"{len(results)} runs, {failed} refused by the model; wrote {out}")
    if args.plot:
        sweep.plot(spec, settings, results, Path(args.plot), f"{proto.name}: {', '.join(spec.names)}")
        print(f"wrote {args.plot}")
    return 0


def cmd_workloop(args) -> int:
    from muscle_fmu import workloop
    from muscle_fmu.fit import param_files
    from muscle_fmu.fmu.build import build
    from muscle_fmu.fmu.native import NativeModel

    loop = workloop.Loop(args.shape, args.amplitude, args.frequency, args.cycles, args.phase, args.pulses,
                         args.rate, args.width, args.volts, args.x_mean, args.lead)
    loop.check()
    params = {**(param_files.read(args.params) if args.params else {}), **_settings(args.set)}
    fmu = args.fmu or build()
    out = Path(args.out)
    if out.suffix != ".csv":
        raise ModelError(f"--out {out}: expected a .csv file name")
    if args.sweep:
        name, values = _workloop_sweep(args.sweep)
        results = workloop.sweep(loop, name, values, params, fmu, args.workers, args.scheduler, not args.quiet)
        files.write_text(out, workloop.sweep_csv(loop, name, values, results))
        print(f"{len(values)} work loops over {name}; wrote {out}")
        return 0
    native = NativeModel(fmu)
    result = workloop.run(loop, params, native)
    print(f"work loop: {workloop.describe(loop)}")
    print(result.table())
    files.write_text(out, result.csv_text())
    print(f"wrote {out}")
    if args.plot:
        workloop.plot(result, Path(args.plot), f"{loop.shape} {loop.frequency:g} Hz, +-{loop.amplitude * 1e3:g} mm; "
                      f"{loop.pulses} pulses at phase {loop.phase:g}")
        print(f"wrote {args.plot}")
    return 0


def cmd_machine(args) -> int:
    from muscle_fmu.fit import param_files
    from muscle_fmu.fmu.build import build
    from muscle_fmu.bodies.machines import command as mc
    params = {**(param_files.read(args.params) if args.params else {}), **_settings(args.set)}
    stim = {k: getattr(args, k) for k in ("amplitude", "frequency", "pulse_width") if getattr(args, k) is not None}
    fmu = args.fmu or build()
    out = Path(args.out or f"{args.machine}.csv")
    if out.suffix != ".csv":
        raise ModelError(f"--out {out}: expected a .csv file name")
    if args.sweep:
        setting, values = _workloop_sweep(args.sweep)
        results = mc.sweep(args.machine, setting, values, stim, params, args.duration, fmu, args.workers,
                           args.scheduler, not args.quiet)
        files.write_text(out, mc.sweep_csv(setting, values, results))
        print(f"{len(values)} runs of the {args.machine} over {setting}; wrote {out}")
        if args.plot:
            mc.plot_sweep(args.machine, setting, values, results, Path(args.plot))
            print(f"wrote {args.plot}")
        return 0
    r = mc.run_one(args.machine, stim, params, args.duration, fmu=fmu, progress=not args.quiet,
                   frames=args.frames if args.strip else 0, target=args.target_amplitude)
    print(f"{args.machine}, {args.duration:g} s:")
    print(mc.describe(r.summary))
    files.write_text(out, mc.motion_csv(r.columns))
    print(f"wrote {out}")
    title = f"{args.machine}: " + ", ".join(f"{k} {v:g}" for k, v in stim.items())
    if args.plot:
        mc.plot_motion(args.machine, r.columns, Path(args.plot), title)
        print(f"wrote {args.plot}")
    if args.strip:
        mc.write_strip(r.summary["frames"], Path(args.strip), title)
        print(f"wrote {args.strip}")
    return 0


def _workloop_sweep(spec: str):
    """NAME=LO:HI:N (N values from LO to HI) or NAME=V1,V2,...: the values of one loop setting."""
    import numpy as np

    from muscle_fmu.model.params import parse_number
    name, sep, rest = spec.partition("=")
    name = name.strip()
    if not sep or not rest:
        raise ModelError(f"--sweep {spec}: expected NAME=LO:HI:N or NAME=V1,V2,..., e.g. phase=-0.3:0.5:9")
    parts = rest.split(":")
    if len(parts) == 1:
        return name, [parse_number(v, f"--sweep {name}") for v in rest.split(",")]
    if len(parts) != 3 or not parts[2].strip().isdigit() or int(parts[2]) < 2:
        raise ModelError(f"--sweep {spec}: expected NAME=LO:HI:N with N >= 2 whole, e.g. phase=-0.3:0.5:9")
    lo, hi = (parse_number(p, f"--sweep {name}") for p in parts[:2])
    return name, [float(v) for v in np.linspace(lo, hi, int(parts[2]))]


def _range(text: str, flag: str, unit: str) -> tuple[float, float]:
    from muscle_fmu.model.params import parse_number
    lo, sep, hi = text.partition(":")
    if not sep:
        raise ModelError(f"{flag} {text}: expected LOW:HIGH in {unit}")
    return parse_number(lo, flag), parse_number(hi, flag)


def cmd_plan(args) -> int:
    import numpy as np

    from muscle_fmu import parallel
    from muscle_fmu.fit import param_files
    from muscle_fmu.fmu.build import build
    from muscle_fmu.model.params import resolve
    from muscle_fmu.plan import planner, report, targets
    from muscle_fmu.plan.decisions import parse_vary
    params = {**(param_files.read(args.params) if args.params else {}), **_settings(args.set)}
    stop = args.stop_time if args.stop_time is not None else targets.stop_time(args.target, 1.5)
    if not (stop > 0.0 and args.dt > 0.0 and stop / args.dt <= 1e6):
        raise ModelError(f"--stop-time {stop:g} s with --dt {args.dt:g} s: expected both > 0 and at most 1e6 points")
    times = np.arange(1, int(round(stop / args.dt)) + 1) * args.dt
    config = planner.PlanConfig(args.frequency, args.width, _range(args.amplitude, "--amplitude", "V"), args.dt,
                                args.charge_weight, args.max_charge, workers=args.workers, vary=parse_vary(args.vary),
                                width_range=_range(args.width_range, "--width-range", "s"),
                                max_frequency=args.max_frequency, min_interval=args.min_interval, level=args.level,
                                solver=args.solver)
    fmu = args.fmu or build()
    try:
        result = planner.plan(targets.sampled(args.target, times), times, params, parallel.library_bytes(fmu), config)
    except planner.OutOfReach as e:
        print(f"muscle-fmu plan: {e}", file=sys.stderr)
        return 3
    print(report.table(result, config))
    written = report.write(result, config, resolve(params), Path(args.out) if args.out else None,
                           Path(args.json) if args.json else None)
    if args.plot:
        report.plot(result, Path(args.plot), args.target)
        written.append(Path(args.plot))
    written.append(_plan_ssp(Path(args.ssp) if args.ssp else Path(fmu).parent / "plan.ssp", Path(fmu), result,
                             params, stop))
    for p in written:
        print(f"wrote {p}")
    return 0


def cmd_closed_loop(args) -> int:
    from muscle_fmu.fit import param_files
    from muscle_fmu.fmu.build import build
    from muscle_fmu.control import closed_loop as loop
    from muscle_fmu.control.systems import build_system, write_ssp

    target = loop.parse_target(args.target)
    fmu = build()
    fit = param_files.read(args.params) if args.params else {}
    plant = {**fit, **_settings(args.plant_set)}      # the muscle in the loop; an MPC's model is the fit
    if args.controller == "mpc":
        return _closed_loop_mpc(args, fmu, fit, plant)
    controller, ssp = build_system(fmu.parent, fmu)
    if args.controller == "native":
        controller, ssp = fmu.parent / "controller_native.fmu", fmu.parent / "closed_loop_native.ssp"
    if plant:                                         # the SSP masters take the muscle from its bindings
        ssp = write_ssp(fmu.parent / "closed_loop_fit.ssp", fmu, controller, plant)
    try:
        trace = loop.run(args.master, fmu, controller, ssp, args.stop_time, args.step, target, plant or None)
    except loop.LoopStopped as e:      # a component refused: keep what was computed, say why
        print(f"muscle-fmu closed-loop: {e}", file=sys.stderr)
        if args.out and e.trace is not None:
            loop.write_csv(e.trace, Path(args.out))
            print(f"wrote {args.out} (the steps before the stop)")
        return 3
    print(loop.report(trace, target, args.master))
    return _write_loop(args, trace, args.master)


def _write_loop(args, trace, label: str) -> int:
    from muscle_fmu.control import closed_loop as loop
    if args.out:
        loop.write_csv(trace, Path(args.out))
        print(f"wrote {args.out}")
    if args.plot:
        loop.plot(trace, Path(args.plot), f"{args.target} ({label})")
        print(f"wrote {args.plot}")
    return 0


def _plan_ssp(out: Path, fmu: Path, result, params: dict, stop: float) -> Path:
    """The plan as a system: the stimulator FMU carrying it, driving the muscle with `params`."""
    import tempfile

    from muscle_fmu.model.params import resolve
    from muscle_fmu.control.systems import write_plan_ssp
    from muscle_fmu.control.stimulator import build_stimulator
    with tempfile.TemporaryDirectory() as tmp:
        stimulator = build_stimulator(Path(tmp) / "stimulator.fmu", result.schedule, resolve(params),
                                      fmu.parent / "gen")
        return write_plan_ssp(out, fmu, stimulator, stop, params)


def _closed_loop_mpc(args, fmu, model: dict, plant: dict) -> int:
    from muscle_fmu import parallel
    from muscle_fmu.model.params import resolve
    from muscle_fmu.plan import mpc
    from muscle_fmu.control import closed_loop as loop
    config = mpc.MPCConfig(horizon=args.horizon, every=args.every, step=args.step)
    trace, given, plans = mpc.run(fmu, parallel.library_bytes(fmu), args.target, args.stop_time, model, plant, config)
    target = loop.parse_target(args.target)
    print(loop.report(trace, target, "python (mpc)"))
    print(f"  plans                      {plans} (every {args.every} pulses, {args.horizon:g} s ahead)")
    print(f"  charge                     {given.charge(resolve(plant)):.4g} C")
    return _write_loop(args, trace, "mpc")


def cmd_cross_check(args) -> int:
    from fmpy.cross_check.validate_vendor_repo import validate_repo

    from muscle_fmu.fmu import cross_check
    from muscle_fmu.fmu.build import build, fmi3_beside
    out = Path(args.dir)
    given = args.fmu or args.fmu3
    fmu = Path(args.fmu) if args.fmu else None if given else build()
    fmu3 = Path(args.fmu3) if args.fmu3 else None if given else fmi3_beside(fmu)
    checked = cross_check.write(out, fmu, fmu3)
    for (version, kind, model), problem in sorted(checked.items()):
        print(f"fmpy FMI {version} {kind} {model}: {'passed' if problem is None else problem}")
    _, _, problems = validate_repo(str(out))        # (FMU count, result count, problems): checks 1.0 and 2.0
    print(f"fmpy.cross_check.validate_vendor_repo (FMI 1.0 and 2.0 trees): {len(problems)} problem(s)")
    if fmu3 is not None:
        more = cross_check.check_fmi3_tree(out)
        print(f"fmpy's folder checks on the FMI 3.0 tree: {len(more)} problem(s)")
        problems = problems + more
    for p in problems:
        print(f"  {p}")
    return 0 if not problems and all(p is None for p in checked.values()) else 3


def cmd_sensitivity(args) -> int:
    from muscle_fmu.fit import sensitivity
    from muscle_fmu.fmu.build import build

    names = args.protocol or list(sensitivity.DEFAULT_PROTOCOLS)
    ranked = sensitivity.compute(args.fmu or build(), names)
    print(sensitivity.format_table(ranked, names))
    sensitivity.plot(ranked, names, Path(args.plot))
    print(f"wrote {args.plot}")
    return 0


def cmd_demo(args) -> int:
    from muscle_fmu.demo import main as demo_main
    return demo_main(args.out)


def _baseline_options(p) -> None:
    p.add_argument("--baseline", choices=["auto", "rest", "drift", "step", "step+drift"],
                   help="each trial's baseline: rest (its resting tension, the mean before the first stimulus; "
                   "the default where every trial's length is imposed, whose passive force the model makes), "
                   "drift (plus a linear drift), step (from the resting tension to the record's relaxed tail "
                   "by a first-order change after the first stimulus: the resting tension a contraction takes), "
                   "step+drift, or auto (default: the form each trial supports, by a significance test)")
    p.add_argument("--offset-margin", type=float, metavar="NEWTONS",
                   help="how far an offset may move from the resting tension (default: 3 noise levels)")


def _parallel_options(p) -> None:
    p.add_argument("--quiet", action="store_true", help="no progress bar (it is drawn only on a terminal anyway)")
    p.add_argument("--workers", type=_workers, help="worker processes (default: every core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on this Dask distributed scheduler "
                   "(tcp://HOST:PORT) instead of local processes")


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
    s.add_argument("--params", help="parameter set from `identify`: FIT.json or FIT.ssv")
    s.add_argument("--stop-time", type=float, help="override the protocol's stop time [s]")
    s.add_argument("--out", help="write the trace as CSV")
    s.add_argument("--plot", help="write a PNG of the three stages")
    s.set_defaults(func=cmd_simulate)

    r = sub.add_parser("reference", help="regenerate validation/reference/*.csv")
    r.set_defaults(func=cmd_reference)

    b = sub.add_parser("build", help="build build/muscle.fmu (FMI 2.0) and build/muscle_fmi3.fmu (FMI 3.0) "
                       "from fmu_src/ and the variable table")
    b.add_argument("--out", default=None, help="FMI 2.0 FMU path (default build/muscle.fmu; the FMI 3.0 one "
                   "is written beside it as NAME_fmi3.fmu)")
    b.add_argument("--platform", help="comma-separated binaries to build: linux64, win64 "
                   "(default: linux64, and win64 when x86_64-w64-mingw32-gcc is installed)")
    b.set_defaults(func=cmd_build)

    pa = sub.add_parser("path", help="print where the built FMU is (the one installed with the package)")
    pa.set_defaults(func=cmd_path)

    v = sub.add_parser("validate", help="run every protocol through both FMUs (fmpy) against the references")
    v.add_argument("--fmu", default=None, help="one FMU to check, 2.0 or 3.0 (default: build both and check both)")
    v.add_argument("--protocol", action="append", help="only these protocols")
    v.add_argument("--steps", help="CS communication steps, comma-separated (default 1e-5,1e-4,1e-3,1e-2)")
    v.set_defaults(func=cmd_validate)

    i = sub.add_parser("identify", help="fit the model to measured trials (CSV)")
    i.add_argument("trials", nargs="+", metavar="TRIAL.csv")
    i.add_argument("--out", action="append", help="FIT.json and/or FIT.ssv (repeatable)")
    i.add_argument("--columns", help="column names, e.g. time=time_s,f=force_N,stim=stim")
    i.add_argument("--fit", help="comma-separated parameters to fit (default f_max,c_0,k_s0,alpha,a_c2,a_mc1,t_0; "
                   "t_0 starts at the measured onset lag; --set t_0=... holds it); 'auto' (alone or "
                   "with names added to the default): fit, hold what the data do not determine, fit again")
    i.add_argument("--per-trial", help="parameters fitted separately for each trial, e.g. amplitude")
    i.add_argument("--bounds", action="append", default=[], metavar="NAME=LOW:HIGH")
    i.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="fixed value for every trial (e.g. k_l, amplitude); a parameter of the default set "
                   "given here is held, one named in --fit starts from it")
    i.add_argument("--starts", type=int, help="local searches (--method): from the start values the "
                   "data give and from the best points of the screen (default 4; 1 where every trial's length "
                   "is imposed)")
    i.add_argument("--screen", type=int, help="points of the Sobol screen over the box around the "
                   "start values (default 256; 0 where every trial's length is imposed; 0: none)")
    i.add_argument("--budget", type=float, metavar="SECONDS", help="the whole fit's time budget, the screen and the "
                   "first local search included: it ends at its best point so far and says so")
    i.add_argument("--method", choices=["auto", "slsqp", "trf"], default="auto", help="the local search: "
                   "least_squares' trust-region reflective method (the viscosity constraints as a penalty), or SLSQP "
                   "with the constraints (2-4x slower on every set measured: docs/identification.md); auto "
                   "(default): trf")
    i.add_argument("--dt", type=float, default=5e-4, help="resampling interval of the force [s]")
    i.add_argument("--plot", help="PNG of measured vs fitted force")
    i.add_argument("--fmu", help="FMU whose batch library runs the model (default: build it)")
    i.add_argument("--rtol", type=float, help="integrator tolerance during the fit (default: from the "
                   "data's noise, 1e-9..1e-6; the reported residuals are at the default 1e-9)")
    i.add_argument("--weights", choices=["range", "noise", "none"],
                   help="how the trials of a joint fit count: each by its own force range (default), "
                   "by its noise level, or unweighted (summed squared error in N^2; the default where every "
                   "trial's length is imposed)")
    i.add_argument("--work-weight", type=float, default=0.0, metavar="W",
                   help="also fit the net work of each stimulated cycle of a trial whose imposed length "
                   "cycles (work loops), at this weight: 1 weighs a cycle's work error as a force error of "
                   "that size along the whole cycle (fit/work.py; default 0: the force alone)")
    i.add_argument("--warm-start", metavar="FIT.json", help="another fit of this muscle (identify --out, e.g. of "
                   "more of its recordings): after the command's own fit, one local search from that fit's "
                   "optimum in that fit's form (its fitted names, and those this command fits that it lacks); the fit the significance rule prefers is "
                   "kept and the report says which and why (fit/warm.py); with --starts 0 that search alone")
    _off_on_auto(i, "--activation", extra=("smooth",), help=(
        "the activation stage (tau_act: eq. (8) reads calcium lagged by it; docs/model.md, section 7): "
        "off (default, the paper's model), on (fit tau_act), auto (the default when given alone): fit it "
        "and keep it only where it lowers the cost beyond what one more parameter explains, then its "
        "second lag (tau_act2, two lags in series) by the same rule; or smooth: where the fit without it "
        "makes a fused train's force ripple more than 2x the measured above 50 Hz, hold the shortest lag "
        "of 10, 14, 20 ms that brings it within; the report says which, why, and at what cost"))
    _off_on_auto(i, "--buffer", help=(
        "the calcium buffer (k_buf, Ca_buf, tau_buf: it binds calcium while it has room and gives it "
        "back slowly, so relaxation lengthens with the train; docs/model.md, section 10): off (default, "
        "the paper's model), on (fit it), auto (the default when given alone): fit it and keep it only "
        "where it lowers the cost beyond what three more parameters explain; the report says which and why"))
    _off_on_auto(i, "--slow-buffer", help=(
        "a second, slow calcium buffer beside the first (k_buf2, Ca_buf2, tau_buf2: it fills over a "
        "trial's bursts and gives calcium back over seconds, a memory across bursts; docs/model.md, "
        "section 10a): off (default), on (fit it), auto (the default when given alone): tried on the fit "
        "every other choice made and kept by --buffer auto's rule; the report says which and why"))
    _off_on_auto(i, "--potentiation", help=(
        "the force capacity as a potentiation (k_fc, tau_fc and a negative gain g_fc: the force grows with "
        "the release, up to 1 - g_fc, and the growth decays with tau_fc; docs/model.md, section 5a): off "
        "(default), on (fit it), auto (the default when given alone): tried on the fit every other choice "
        "made and kept by --buffer auto's rule; not beside the capacity's fatigue; the report says which and why"))
    i.add_argument("--fatigue", nargs="?", const="auto", choices=["auto", "store", "capacity"],
                   help="fit a fatigue mechanism too: the SR store (k_sr, tau_sr; docs/model.md, section 4), "
                   "which fades the release, or the force capacity (k_fc, tau_fc; section 5), which lowers "
                   "f_max in a long train; alone (auto) it fits both and keeps the one the data support, "
                   "saying which. The drains start from the first pulse (k_sr) and the measured sag (k_fc) "
                   "unless --set gives them; listing one in --fit alone fits just those")
    i.add_argument("--each", action="store_true", help="fit every recording on its own (in parallel): "
                   "one JSON per recording and summary.csv in --out-dir")
    i.add_argument("--out-dir", default="fits", help="folder for --each (default fits/)")
    i.add_argument("--group-by", metavar="KEY", help="with --each: fit the trials whose sidecars give KEY the same "
                   "value together (one fit per animal or day: GROUP.json), then `predict` the rest")
    i.add_argument("--no-baseline", action="store_true", help="skip the Ding 2003 force model that is fitted "
                   "beside the paper's as a yardstick (fit/ding.py; an isometric model, so never where every "
                   "trial's length is imposed)")
    _baseline_options(i)
    _parallel_options(i)
    i.set_defaults(func=cmd_identify)

    w = sub.add_parser("sweep", help="run a protocol over a grid or random samples of settings")
    w.add_argument("--protocol", default="tetanus", help="name in validation/protocols.toml")
    w.add_argument("--grid", action="append", default=[], metavar="NAME=LO:HI:N",
                   help="N evenly spaced values (repeatable: the cartesian product)")
    w.add_argument("--random", action="append", default=[], metavar="NAME=LO:HI",
                   help="uniform random values (with --samples)")
    w.add_argument("--samples", type=int, help="number of random samples")
    w.add_argument("--seed", type=int, default=0, help="seed of the random samples")
    w.add_argument("--params", help="parameter set from `identify`: FIT.json or FIT.ssv")
    w.add_argument("--out", required=True, help="CSV, one row per run")
    w.add_argument("--plot", help="PNG: force against one swept setting, or a map of two")
    w.add_argument("--fmu", help="FMU whose batch library runs the model (default: build it)")
    _parallel_options(w)
    w.set_defaults(func=cmd_sweep)

    pr = sub.add_parser("predict", help="run a fit on recordings it was not fitted to")
    pr.add_argument("fit", metavar="FIT.json", help="parameters from `identify` (FIT.json or FIT.ssv)")
    pr.add_argument("trials", nargs="+", metavar="TRIAL.csv")
    pr.add_argument("--columns", help="column names, e.g. time=time_s,f=force_N,stim=stim")
    pr.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a value for every trial (e.g. amplitude for a stim gate)")
    pr.add_argument("--dt", type=float, default=5e-4, help="resampling interval of the force [s]")
    pr.add_argument("--out", help="per trial R2, RMSE, peak and time-to-peak error, the Ding 2003 baseline's "
                    "and a repeat's R2: a .csv table or .json")
    pr.add_argument("--plot", help="a .png with every trial, or a folder: one figure per trial and summary.png "
                    "(R2 per trial and their distribution)")
    pr.add_argument("--fmu", help="FMU whose batch library runs the model (default: build it)")
    _baseline_options(pr)
    pr.set_defaults(func=cmd_predict)

    cl = sub.add_parser("closed-loop", help="the muscle under PI force control (build/closed_loop.ssp)")
    cl.add_argument("--target", default="step:0.35@0.1",
                    help="step:LEVEL[@T0] | ramp:LEVEL:DURATION[@T0] | sine:MEAN:AMPLITUDE:FREQUENCY[@T0] | "
                    "table:T=F,T=F,... (N, s, Hz)")
    cl.add_argument("--master", choices=["plain", "fmpy", "libcosim"], default="fmpy")
    cl.add_argument("--controller", choices=["python", "native", "mpc"], default="python",
                    help="the pythonfmu PI controller, its native C twin (no Python in the host), or mpc: "
                    "receding-horizon plans on the model, in this Python master (--master does not apply)")
    cl.add_argument("--plant-set", action="append", default=[], metavar="NAME=VALUE",
                    help="a plant parameter that differs from the controller's model, e.g. f_max=0.563")
    cl.add_argument("--horizon", type=float, default=0.2, help="mpc: seconds planned ahead")
    cl.add_argument("--every", type=int, default=1, help="mpc: pulses given between plans")
    cl.add_argument("--step", type=float, default=1e-3, help="communication step [s]")
    cl.add_argument("--stop-time", type=float, default=1.5)
    cl.add_argument("--params", help="muscle parameters from `identify` (FIT.json or FIT.ssv)")
    cl.add_argument("--out", help="CSV: time, force, target, amplitude, calcium")
    cl.add_argument("--plot", help="PNG: target and force, amplitude, calcium")
    cl.set_defaults(func=cmd_closed_loop)

    pl = sub.add_parser("plan", help="the pulse schedule that makes the muscle follow a force target")
    pl.add_argument("target", help="step:LEVEL[@T0] | ramp:LEVEL:DURATION[@T0] | sine:MEAN:AMPLITUDE:FREQUENCY[@T0] "
                    "| table:T=F,... (N, s, Hz), or a CSV with columns time, f")
    pl.add_argument("--stop-time", type=float, help="end of the plan [s] (default: 1.5 s, or a CSV's last time)")
    pl.add_argument("--params", help="the muscle: FIT.json or FIT.ssv from identify (default: the table's)")
    pl.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a parameter, e.g. k_l=100")
    pl.add_argument("--frequency", type=float, default=50.0, help="pulse frequency [Hz] (default 50)")
    pl.add_argument("--width", type=float, default=4e-4, help="pulse width [s] (default 0.4 ms)")
    pl.add_argument("--amplitude", default="0:10", metavar="LOW:HIGH", help="the stimulator's range [V] (default 0:10)")
    pl.add_argument("--vary", default="amplitude", help="what is decided per pulse: amplitude, width, timing, or "
                    "several comma separated (default amplitude)")
    pl.add_argument("--width-range", default="2e-5:1e-3", metavar="LOW:HIGH", help="pulse widths with --vary width [s]")
    pl.add_argument("--max-frequency", type=float, default=100.0, help="successive onsets at most this often [Hz]")
    pl.add_argument("--min-interval", type=float, default=1e-3, help="from a pulse's end to the next onset [s]")
    pl.add_argument("--level", type=float, help="the amplitude where it is not varied [V] (default: HIGH)")
    pl.add_argument("--solver", default="auto", help="auto (the default: least-squares with bounds only, else "
                    "slsqp), least-squares, slsqp, trust-constr, or ipopt (needs casadi)")
    pl.add_argument("--charge-weight", type=float, default=0.0, help="weight of the charge (relative to every "
                    "pulse at HIGH) in the cost, beside the relative mean squared tracking error")
    pl.add_argument("--max-charge", type=float, help="the total charge at most [C]")
    pl.add_argument("--dt", type=float, default=1e-3, help="the tracking grid [s]")
    pl.add_argument("--workers", type=int)
    pl.add_argument("--out", help="plan.csv: onset, width, amplitude and charge per pulse")
    pl.add_argument("--json", help="plan.json: settings, cost, tracking RMSE, constraint margins")
    pl.add_argument("--plot", help="PNG: target, planned force, pulses (and the fatigue state where on)")
    pl.add_argument("--ssp", help="the plan as a system: the stimulator FMU carrying it, driving the muscle "
                    "(default: plan.ssp beside the FMU, i.e. build/plan.ssp)")
    pl.add_argument("--fmu")
    pl.set_defaults(func=cmd_plan)

    wl = sub.add_parser("workloop", help="the muscle at a cyclic imposed length with bursts of pulses: net work "
                        "and mean power per cycle (workloopR's definitions)")
    wl.add_argument("--shape", choices=["sine", "triangle"], default="sine", help="the length's shape (default sine)")
    wl.add_argument("--amplitude", type=float, default=1e-3, help="half the peak-to-peak length change [m] "
                    "(default 1e-3)")
    wl.add_argument("--frequency", type=float, default=5.0, help="cycle frequency [Hz] (default 5)")
    wl.add_argument("--cycles", type=int, default=3, help="number of cycles (default 3)")
    wl.add_argument("--phase", type=float, default=0.0, help="each burst's first pulse, in cycles after the "
                    "longest length (the start of shortening); negative: before it (default 0)")
    wl.add_argument("--pulses", type=int, default=4, help="pulses per burst (default 4)")
    wl.add_argument("--rate", type=float, default=100.0, help="pulse rate within a burst [Hz] (default 100)")
    wl.add_argument("--width", type=float, default=1e-3, help="pulse width [s] (default 1e-3)")
    wl.add_argument("--volts", type=float, default=6.6, help="pulse amplitude [V] (default 6.6)")
    wl.add_argument("--x-mean", type=float, default=0.0, help="mean end displacement x_in [m], shortening "
                    "positive (a fit on absolute lengths: minus the mean length; default 0)")
    wl.add_argument("--lead", type=float, default=0.1, help="rest at the longest length before the first cycle [s]")
    wl.add_argument("--params", help="the muscle: FIT.json or FIT.ssv from identify (default: the table's)")
    wl.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override a parameter")
    wl.add_argument("--sweep", metavar="NAME=LO:HI:N", help="net work over phase, pulses, frequency, rate, volts "
                    "or amplitude (N values, or V1,V2,...): the work-phase curve")
    wl.add_argument("--out", default="workloop.csv", help="CSV: the trace (or, with --sweep, one row per value)")
    wl.add_argument("--plot", help="PNG: force against length, one loop per cycle")
    wl.add_argument("--fmu", help="FMU whose batch library runs the model (default: build it)")
    _parallel_options(wl)
    wl.set_defaults(func=cmd_workloop)

    mc = sub.add_parser("machine", help="a machine the stimulation drives, in MuJoCo: a flapping fin in water "
                        "(flapping amplitude, frequency, thrust) or a walker (distance, speed); docs/bodies.md")
    mc.add_argument("machine", choices=["flapper", "walker"])
    mc.add_argument("--amplitude", type=float, help="pulse amplitude [V] (default the table's 6.6)")
    mc.add_argument("--frequency", type=float, help="pulse frequency [Hz] (default the table's 35)")
    mc.add_argument("--pulse-width", type=float, help="pulse width [s] (default the table's 4e-4)")
    mc.add_argument("--duration", type=float, default=1.0, help="simulated time [s], stimulated from 0.05 s "
                    "(default 1)")
    mc.add_argument("--target-amplitude", type=float, help="flapper: hold this flapping amplitude [rad] with the "
                    "PI law on the pulse amplitude")
    mc.add_argument("--params", help="the muscle: FIT.json or FIT.ssv from identify (default: the table's)")
    mc.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override a muscle parameter")
    mc.add_argument("--sweep", metavar="NAME=LO:HI:N", help="frequency, amplitude or pulse_width (N values, or "
                    "V1,V2,...): the response curve")
    mc.add_argument("--out", help="CSV of the motion (or, with --sweep, one row per value); default MACHINE.csv")
    mc.add_argument("--plot", help="PNG: force and motion against time (with --sweep: the response curve)")
    mc.add_argument("--strip", help="PNG strip (or .gif) of rendered frames (MUJOCO_GL=egl headless)")
    mc.add_argument("--frames", type=int, default=6, help="frames in --strip (default 6)")
    mc.add_argument("--fmu", help="FMU whose batch library runs the model (default: build it)")
    _parallel_options(mc)
    mc.set_defaults(func=cmd_machine)

    n = sub.add_parser("sensitivity", help="rank parameters by their effect on the force")
    n.add_argument("--protocol", action="append", help="protocols (default tetanus, incomplete_tetanus)")
    n.add_argument("--plot", default="docs/sensitivity.png")
    n.add_argument("--fmu")
    n.set_defaults(func=cmd_sensitivity)

    x = sub.add_parser("cross-check", help="the FMI Cross-Check repository layout: FMUs, references, fmpy's results")
    x.add_argument("dir", help="the repository folder to write (fmus/ and results/ under it)")
    x.add_argument("--fmu", help="the FMI 2.0 FMU (default: build both FMUs)")
    x.add_argument("--fmu3", help="the FMI 3.0 FMU (default: build both FMUs)")
    x.set_defaults(func=cmd_cross_check)

    d = sub.add_parser("demo", help="build the FMU and run the paper's Fig. 7 protocols through it")
    d.add_argument("--out", default="docs/fig7.png", help="figure to write")
    d.set_defaults(func=cmd_demo)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        with stopping.handled():    # SIGTERM, SIGINT, SIGHUP: end the workers, write nothing half-done
            return args.func(args)
    except ModelError as e:
        print(f"muscle-fmu: error: {e}", file=sys.stderr)
        return 2
    except stopping.Stopped as e:
        print(f"muscle-fmu {args.command}: stopped by {e.name}; its workers are ended and no output is "
              "half-written", file=sys.stderr)
        return e.status


if __name__ == "__main__":
    sys.exit(main())
