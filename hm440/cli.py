"""``hm440`` command line: ratios, sim, launch, bench, bag (record, play, info, resim,
reindex), report, compare, reliability, study, tune, warmup, scenarios (README,
"Command line")."""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

from hm440_ros.exit_codes import BAD_INPUT as EXIT_BAD_INPUT
from hm440_ros.exit_codes import FAILED as EXIT_FAILED
from hm440_ros.exit_codes import INTERRUPTED as EXIT_INTERRUPTED
from hm440_ros.exit_codes import OK as EXIT_OK
from hm440_sim.config import ConfigError, load_params, parse_assignments


def _cmd_ratios(args) -> int:
    from hm440_sim.kinematics import Kinematics
    ratios = Kinematics.from_params(load_params(args.params)).ratios()
    if args.json:
        print(json.dumps(ratios, indent=2))
    else:
        for gear, value in ratios.items():
            print(f"{gear:>22}  {value: .4f}")
    return 0


def _cmd_sim(args) -> int:
    if args.plant_only:
        return _sim_plant_only(args)
    return _run_stack(args, in_process=True)


def _trees(args, truth_file: str | None):
    """(truth, belief) parameter trees from the command line: the plant's truth is
    ``truth_file`` with ``--set``; the controller's belief is ``--belief`` (default the
    same file) with ``--set-belief`` -- not the truth's overrides."""
    truth = load_params(truth_file, parse_assignments(args.set or [], "--set"), source="--set")
    belief = load_params(args.belief or truth_file, parse_assignments(args.set_belief or [], "--set-belief"),
                         source="--set-belief")
    return truth, belief


def _warm(groups=None) -> None:
    """Compile the kernels the cache lacks before anything runs (hm440.warmup)."""
    from hm440.warmup import GROUPS, ensure_warm
    ensure_warm(groups or GROUPS)


def _faults(args) -> tuple:
    from hm440_sim.faults import parse_fault
    return tuple(parse_fault(text, "--fault", f"--fault[{i}]") for i, text in enumerate(args.fault or []))


def _sim_plant_only(args) -> int:
    from hm440_sim.scenario import load_scenario
    from hm440_sim.simulate import NonFiniteRun, run, write_outputs
    from hm440_tcu.controllers import check_controller
    scenario = load_scenario(args.scenario)
    scenario.faults += _faults(args)
    truth, belief = _trees(args, args.params)
    from hm440.torques import torque_label, torque_source
    controller = check_controller(args.controller or scenario.tcu.controller, scenario.path, "tcu.controller")
    feedback, estimator = torque_source(args.torques, args.estimator, controller)
    _warm()
    try:
        if controller == "profile" and not estimator and not scenario.faults:
            result = run(scenario, truth)       # the plant's own interpolation of the profiles
        else:   # the controller in the loop, without ROS (hm440.closed_loop)
            from hm440.closed_loop import run_closed_loop
            result = run_closed_loop(scenario, truth, controller=controller, belief=belief, estimator=estimator,
                                     torques=feedback)
            result.stats["controller"] = torque_label(controller, args.torques)
    except NonFiniteRun as exc:             # keep the rows before, and say what happened last
        if len(exc.partial.data):
            write_outputs(exc.partial, args.out)
            print(_wrote(args.out, ("trace.csv", "summary.json")) + " (the rows before it went non-finite)")
        print(f"hm440 sim: FAILED: {exc}", file=sys.stderr)
        return EXIT_FAILED
    extra = {}
    if getattr(result, "tcu", None) is not None:      # the TCU decided when to shift
        from hm440.report import gear_commands
        extra["gear_commands"] = gear_commands(result.step_end_t, result.target_gear)
    summ = write_outputs(result, args.out, extra=extra)
    if args.no_plots:
        figures = []
    else:
        from hm440.report import run_from_result
        figures = _figures(run_from_result(result, args.out), args.out, scenario)
    speed = summ["vehicle_speed_at_second_km_h"]
    print(f"{scenario.name}: {scenario.duration:g} s simulated in {result.wall_integration_s:.2f} s "
          f"({summ['realtime_factor']:.0f}x real time); final vehicle speed "
          f"{summ['final']['vehicle_speed'] * 3.6:.1f} km/h")
    if "18" in speed:
        print(f"vehicle speed at 18 s: {speed['18']:.1f} km/h")
    print(_wrote(args.out, ("trace.csv", "summary.json"), figures))
    return 0


def _figures(run, out_dir: str, scenario) -> list:
    """Figures of a run of ``scenario`` (hm440.report.Run), with the shifts and
    phases hm440_metrics detects."""
    from hm440.report import detect, figures
    run.name, run.variants = scenario.name, scenario.variants
    return figures(run, detect(run), out_dir)


def _default_dir(root: str, scenario: str) -> str:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return os.path.join(root, f"{os.path.splitext(os.path.basename(scenario))[0]}_{stamp}")


def _run_stack(args, in_process: bool) -> int:
    from hm440_sim.scenario import load_scenario
    from hm440.stack import LaunchError, StackOptions, launch, run_in_process, run_problems, shift_table
    from hm440_tcu.controllers import check_controller
    scenario = load_scenario(args.scenario)          # fail early, with exit code 2
    controller = check_controller(args.controller or scenario.tcu.controller, scenario.path, "tcu.controller")
    from hm440.torques import torque_source
    torque_source(args.torques, args.estimator, controller)      # a bad --torques, too
    _trees(args, args.physics)                       # the parameter files and overrides, too
    _faults(args)
    out_dir = args.out or _default_dir("out", args.scenario)
    bag_dir = args.bag or _default_dir("bags", args.scenario)
    options = StackOptions(scenario=args.scenario, mode=args.mode, out_dir=out_dir, bag_dir=bag_dir,
                           params_file=args.ros_params or "", physics_params=args.physics or "",
                           truth_overrides=tuple(args.set or ()), belief_params=args.belief or "",
                           belief_overrides=tuple(args.set_belief or ()), controller=args.controller or "",
                           estimator=args.estimator or "", torques=args.torques or "",
                           faults=tuple(args.fault or ()), rate_hz=args.rate,
                           realtime_factor=args.rtf,
                           compression=args.compression)
    command = "hm440 sim" if in_process else "hm440 launch"
    try:
        interrupted = run_in_process(options)["interrupted"] if in_process else launch(options) != EXIT_OK
        if interrupted:
            print(f"{command}: interrupted; the bag and the trace hold the run up to the stop", file=sys.stderr)
            return EXIT_INTERRUPTED
    except LaunchError as exc:
        print(f"{command}: FAILED: {exc}", file=sys.stderr)
        return exc.code
    recorded = os.path.isfile(os.path.join(bag_dir, "metadata.yaml"))
    if args.no_plots or not recorded:
        figures = []
    else:
        from hm440.report import load_run
        figures = _figures(load_run(bag_dir), out_dir, scenario)
    print(shift_table(bag_dir))
    print(_wrote(out_dir, ("trace.csv", "summary.json"), figures) + (f"; bag {bag_dir}" if recorded else ""))
    problems, warnings = run_problems(args.scenario, bag_dir, out_dir, args.mode, tuple(args.fault or ()))
    for problem in warnings + problems[:-1]:
        print(f"{command}: {problem}", file=sys.stderr)
    if problems:
        print(f"{command}: FAILED: {problems[-1]}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _wrote(out_dir: str, names, figures=()) -> str:
    """'wrote ...' naming only the files that exist."""
    there = [n for n in names if os.path.isfile(os.path.join(out_dir, n))]
    if not there:
        return f"wrote {len(figures)} figures in {out_dir}" if figures else f"wrote nothing in {out_dir}"
    return (f"wrote {os.path.join(out_dir, there[0])}" + "".join(f", {n}" for n in there[1:])
            + (f", {len(figures)} figures" if figures else ""))


def _cmd_launch(args) -> int:
    if args.ros_params_alias and not args.ros_params:
        args.ros_params = args.ros_params_alias
    return _run_stack(args, in_process=False)


def _cmd_bench(args) -> int:
    _warm()
    from hm440.bench import main
    return main(as_json=args.json, scenario=args.scenario, ros_scenario=args.ros_scenario, ros=not args.plant_only,
                study=args.study, study_runs=args.study_runs, loop_of=tuple(args.loop_of or ()), loop=not args.no_loop,
                tune=args.tune, tune_trials=args.tune_trials, loops=not args.no_loops)


def _cmd_bag(args) -> int:
    from hm440_metrics.bag import BagError
    from hm440_metrics.bagtools import bag_info, format_info, reindex
    if args.bag_command == "record":
        return _bag_record(args)
    if args.bag_command == "play":
        return _bag_play(args)
    try:
        if args.bag_command == "info":
            info = bag_info(args.path)
            print(json.dumps(info, indent=2) if args.json else format_info(info))
        elif args.bag_command == "resim":
            from hm440.warmup import STACK
            _warm(STACK)
            from hm440.replay import resimulate
            replay = resimulate(args.path, args.scenario, rate_hz=args.rate)
            print(f"re-simulated {len(replay.t)} states of {args.path} from its pressure commands: "
                  f"largest speed difference {replay.max_abs_error:.3g} rad/s")
        else:
            done = reindex(args.path)
            print(f"reindexed {done['path']}: {done['messages']} messages kept"
                  + ("" if done["was_complete"] else
                     f", {done['truncated_bytes_dropped']} bytes of an unfinished chunk dropped")
                  + (f", {done['corrupt_chunks_dropped']} damaged chunks dropped" if done["corrupt_chunks_dropped"]
                     else ""))
    except BagError as exc:
        print(f"hm440 bag: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:   # a corrupt file: one line, never a traceback
        print(f"hm440 bag: {args.path}: unreadable bag ({type(exc).__name__}: {exc})", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


def _bag_record(args) -> int:
    from rclpy.parameter import Parameter

    from hm440_metrics.bag import BagError
    from hm440_metrics.ros.recorder import RecorderNode

    from hm440_ros.process import run_node

    def recorder(context):
        return RecorderNode(context=context, parameter_overrides=[
            Parameter("bag_dir", value=args.output), Parameter("topics", value=list(args.topics) or [""]),
            Parameter("wall_time", value=bool(args.wall_time))])
    try:
        return run_node(recorder, [sys.argv[0]])
    except BagError as exc:
        print(f"hm440 bag: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _bag_play(args) -> int:
    import rclpy

    from hm440_metrics.bag import BagError
    from hm440_metrics.ros.recorder import BagPlayer
    from hm440_ros.executor import make_executor
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        player = BagPlayer(args.path, rate=args.rate, loop=args.loop, topics=args.topics or None,
                           start_offset=args.start_offset, clock_hz=args.clock, context=context)
        executor = make_executor(context)
        executor.add_node(player)
        pump = lambda: executor.spin_once(timeout_sec=0.0)   # noqa: E731
        player.wait_for_subscribers(args.wait_subscribers, pump)
        player.play(spin_once=pump)
        unacknowledged = player.wait_until_delivered(args.wait_acknowledged)
        print(f"played {player.published} messages from {args.path}")
        if unacknowledged:
            print(f"hm440 bag play: {', '.join(unacknowledged)}: not acknowledged by every subscriber "
                  f"within {args.wait_acknowledged:g} s", file=sys.stderr)
        if player.damage:
            print(f"hm440 bag play: {args.path}: {player.damage}: the bag is not the whole recording",
                  file=sys.stderr)
        return 0
    except BagError as exc:
        print(f"hm440 bag: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    finally:
        rclpy.shutdown(context=context)


def _cmd_compare(args) -> int:
    from hm440.compare import SHIFT_SCENARIOS, compare
    shifts = tuple(args.shifts.split(",")) if args.shifts else tuple(SHIFT_SCENARIOS)
    unknown = [x for x in shifts if x not in SHIFT_SCENARIOS]
    if unknown:
        print(f"hm440 compare: --shifts: unknown shift {unknown[0]!r} (one of {', '.join(SHIFT_SCENARIOS)})",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    out = args.out or _default_dir("out", "compare")
    _warm()
    compare(out, shifts, noise=args.noise, overrides=parse_assignments(args.set or [], "--set"),
            plots=not args.no_plots, stream=sys.stdout)
    print(f"wrote {os.path.join(out, 'comparison.md')}, comparison.json" + ("" if args.no_plots else " and figures"))
    return 0


def _cmd_report(args) -> int:
    from hm440_metrics.bag import BagError
    from hm440.report import missing_in, report
    try:
        print(report(args.paths, as_json=args.json, figure_dir=args.figures, params_file=args.params))
        for path in args.paths:
            for topic, n in missing_in(path).items():
                print(f"hm440 report: {path}: {n} {topic} messages were sent but are not in the bag: "
                      "the shifts are scored on what is", file=sys.stderr)
    except (BagError, ConfigError) as exc:
        print(f"hm440 report: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


def _cmd_reliability(args) -> int:
    _warm()
    from hm440 import reliability
    if args.study == "faults":
        return reliability.faults(args.scenario, args.controller, as_json=args.json)
    if args.study == "files":
        return reliability.files(args.runs, args.seed, args.cli_every, as_json=args.json)
    return reliability.drivers(args.runs, args.seed, args.duration, as_json=args.json)


def _cmd_study(args) -> int:
    from hm440.study import load_study, run_study, study_names
    if args.list:
        for name in study_names():
            study = load_study(name)
            print(f"{name:22} {study.runs:6d} runs  {', '.join(study.controllers):14} {study.description.strip()[:70]}")
        return 0
    if not args.study:
        print("hm440 study: name a study file or a packaged study (--list)", file=sys.stderr)
        return EXIT_BAD_INPUT
    study = load_study(args.study, args.params, args.runs)
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", "", f"must be >= 1, got {args.workers}")
    for note in study.notes:
        print(f"hm440 study: {note}", file=sys.stderr)
    from hm440.study.runner import StudyStopped
    out_dir = args.out or os.path.join("out", "study", study.name)
    _warm()
    try:
        summary = run_study(study, out_dir, args.workers, args.scheduler, args.resume, progress=not args.quiet,
                            plots=not args.no_plots)
    except StudyStopped as exc:
        print(f"hm440 study: {exc}", file=sys.stderr)
        return 1
    for name in ("seed_comparison.md", "comparison.md"):
        path = os.path.join(out_dir, name)
        if os.path.isfile(path):
            with open(path, encoding="utf-8") as handle:
                print(handle.read())
    failed = sum(sum(g["failed"].values()) for g in summary["groups"])
    print(f"{study.name}: {sum(g['runs'] for g in summary['groups'])} runs, {failed} failed "
          f"(by status in summary.json); table, summary, sensitivity and figures in {out_dir}")
    return 0


def _cmd_tune(args) -> int:
    from hm440.tune import load_tune, run_tune, tune_names
    if args.list:
        for name in tune_names():
            tune = load_tune(name)
            print(f"{name:12} {tune.trials:5d} trials x {tune.samples.runs + tune.nominal_sample:4d} samples  "
                  f"{tune.controller:6} {', '.join(tune.scenarios)[:40]:40} {tune.description.strip()[:60]}")
        return 0
    if not args.tune:
        print("hm440 tune: name a tune file or a packaged tune (--list)", file=sys.stderr)
        return EXIT_BAD_INPUT
    tune = load_tune(args.tune, args.params, args.trials, args.runs)
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", "", f"must be >= 1, got {args.workers}")
    for note in tune.samples.notes:
        print(f"hm440 tune: {note}", file=sys.stderr)
    from hm440.study.runner import StudyStopped
    from hm440.tune.report import write_outputs
    out_dir = os.path.abspath(args.out or os.path.join("out", "tune", tune.name))
    workers = args.workers or os.cpu_count() or 1
    _warm(("fused",))
    try:
        result = run_tune(tune, out_dir, workers, args.scheduler, args.resume, progress=not args.quiet)
        summary = write_outputs(tune, result, out_dir, workers, args.scheduler, held_out=not args.no_holdout,
                                plots=not args.no_plots)
    except StudyStopped as exc:
        print(f"hm440 tune: {exc}", file=sys.stderr)
        return 1
    if os.path.isfile(os.path.join(out_dir, "holdout.md")):
        with open(os.path.join(out_dir, "holdout.md"), encoding="utf-8") as handle:
            print(handle.read())
    best, hand = summary["best"], summary["hand_set"]
    for name, value in best["gains"].items():
        print(f"  {name:44} {hand['gains'][name]:12.6g} -> {value:.6g}")
    timing = summary["timing"]
    print(f"{tune.name}: best trial {best['trial']} objective {best['objective']:.6g} (hand-set {hand['objective']:.6g}); "
          f"{timing['trials_run']} trials run in {timing['wall_s']:.0f} s ({timing['runs_per_s']:.0f} runs/s); "
          f"belief {summary['belief_file']} (--belief); trials, summary and figures in {out_dir}")
    return 0


def _cmd_warmup(args) -> int:
    from hm440.warmup import GROUPS, ensure_warm, is_warm
    took = ensure_warm(tuple(args.group or GROUPS), force=args.force)
    if not took:
        print(f"hm440 warmup: the kernels are compiled ({', '.join(g for g in GROUPS if is_warm(g))})")
    return 0


def _cmd_scenarios(args) -> int:
    from hm440_sim.scenario import load_scenario, scenario_names
    for name in scenario_names():
        print(f"{name:16} {load_scenario(name).description.strip().splitlines()[0][:90]}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from hm440_observer.estimator import estimator_names
    from hm440_tcu.controllers import controller_names
    parser = argparse.ArgumentParser(prog="hm440", description="GM Hydramatic 440 powertrain simulator")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("ratios", help="gear ratios from the gear set's kinematic matrices")
    p.add_argument("--json", action="store_true")
    p.add_argument("--params", help="parameter YAML (default: the packaged hm440.yaml)")
    p.set_defaults(func=_cmd_ratios)
    for name, helptext in (("sim", "the stack's four nodes in this process (in-process executor)"),
                           ("launch", "the stack's four nodes as separate processes")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("scenario", help="scenario name or YAML path")
        p.add_argument("--out", help="folder for trace.csv, summary.json, figures (default out/NAME_TIME)")
        p.add_argument("--bag", help="bag folder (default bags/NAME_TIME)")
        p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
        p.add_argument("--controller", choices=controller_names(),
                       help="shift control (default: the scenario's)")
        p.add_argument("--estimator", choices=estimator_names(),
                       help="torque estimator (the stack's observer: default thau; --plant-only: none unless "
                            "named)")
        p.add_argument("--torques", choices=("truth",) + estimator_names(),
                       help="element torques a controller with torque feedback (smc) reads: truth (the plant's, "
                            "an oracle; default) or an estimator's, which the observer then runs")
        p.add_argument("--set", action="append", metavar="NAME=VALUE",
                       help="override a parameter of the plant's truth, e.g. friction.mu_a=0.07 (repeatable)")
        p.add_argument("--set-belief", action="append", metavar="NAME=VALUE",
                       help="override a parameter of the TCU's and the observer's belief only (repeatable)")
        p.add_argument("--fault", action="append", metavar="KIND:key=value,...",
                       help="inject a fault (repeatable), e.g. sensor_noise:signal=turbine,sigma=0.5 or "
                            "valve_leak:element=c2,fraction=0.2 (hm440_sim/faults.py lists the kinds)")
        p.add_argument("--belief", metavar="FILE",
                       help="parameter YAML of the TCU's and the observer's belief (default: the plant's file)")
        p.add_argument("--ros-params", "--params-file", dest="ros_params",
                       help="ROS parameter file (--ros-args --params-file) for every node")
        p.add_argument("--physics", help="physics/TCU parameter YAML (default: the packaged hm440.yaml)")
        p.add_argument("--rate", type=float, default=1000.0, help="control rate, Hz")
        p.add_argument("--rtf", type=float, default=1.0, help="realtime mode: real-time factor (0 = flat out)")
        p.add_argument("--compression", choices=("none", "zstd", "lz4"), default="none",
                       help="bag chunk compression")
        p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
        if name == "sim":
            p.add_argument("--plant-only", action="store_true",
                           help="no ROS: the plant library on the scenario's profiles, or with the TCU's "
                                "logic in the loop for open/pid scenarios")
            p.add_argument("--params", help="with --plant-only: the physics parameter YAML")
            p.set_defaults(func=_cmd_sim)
        else:
            p.add_argument("--params", dest="ros_params_alias", help="same as --ros-params")
            p.set_defaults(func=_cmd_launch)
    p = sub.add_parser("bench", help="real-time factor and where the time goes")
    p.add_argument("--json", action="store_true")
    p.add_argument("--scenario", default="seed-5.3", help="plant real-time factor scenario")
    p.add_argument("--ros-scenario", default="shift-12", help="ROS stack rates scenario (first 3 s)")
    p.add_argument("--plant-only", action="store_true", help="skip the ROS stack measurements")
    p.add_argument("--study", action="store_true", help="also time the seed-6.2 study (1000 runs) and Dask")
    p.add_argument("--study-runs", type=int, help="runs of that study (default its 1000; reported per 1000)")
    p.add_argument("--tune", action="store_true", help="also time hm440 tune pid-1-2 (200 trials x 65 runs)")
    p.add_argument("--tune-trials", type=int, help="trials of that tune (default its 200; reported per 200)")
    p.add_argument("--loop-of", action="append", metavar="DIR",
                   help="also time the user's loop of the checkout in DIR (with its own .venv), side by side")
    p.add_argument("--no-loop", action="store_true", help="skip the user's loop (setup, sim, launch, main job)")
    p.add_argument("--no-loops", action="store_true",
                   help="skip the closed loops timed compiled and in Python (SMC, SMC on kalman, drive-wot)")
    p.set_defaults(func=_cmd_bench)
    p = sub.add_parser("bag", help="inspect and repair rosbag2 MCAP bags")
    bag_sub = p.add_subparsers(dest="bag_command", required=True)
    q = bag_sub.add_parser("info", help="files, duration, message counts and rates per topic")
    q.add_argument("path")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=_cmd_bag)
    q = bag_sub.add_parser("record", help="record live topics (all by default) into a new bag")
    q.add_argument("topics", nargs="*", help="topics to record (default: every topic, as they appear)")
    q.add_argument("-o", "--output", required=True, help="bag folder to create")
    q.add_argument("--wall-time", action="store_true",
                   help="log messages without a stamp on the wall clock (default: the simulated time of /clock, "
                        "0 before the first, as rosbag2 with use_sim_time: one time base per bag)")
    q.set_defaults(func=_cmd_bag)
    q = bag_sub.add_parser("play", help="republish a bag with its recorded timing")
    q.add_argument("path")
    q.add_argument("--rate", type=float, default=1.0, help="time scale (2 = twice as fast)")
    q.add_argument("--loop", action="store_true")
    q.add_argument("--topics", nargs="+", help="only these topics")
    q.add_argument("--start-offset", type=float, default=0.0, help="skip the first S seconds")
    q.add_argument("--clock", type=float, default=0.0, help="publish /clock from the bag's time at HZ")
    q.add_argument("--wait-subscribers", type=float, default=0.0,
                   help="first wait up to S seconds for every topic to have a subscriber")
    q.add_argument("--wait-acknowledged", type=float, default=5.0,
                   help="at the end, wait up to S seconds for every subscriber to acknowledge every message")
    q.set_defaults(func=_cmd_bag)
    q = bag_sub.add_parser("resim", help="drive the plant from a bag's recorded commands, compare the speeds")
    q.add_argument("path")
    q.add_argument("--scenario", required=True, help="the scenario the bag was recorded on")
    q.add_argument("--rate", type=float, default=1000.0, help="the run's control rate, Hz")
    q.set_defaults(func=_cmd_bag)
    q = bag_sub.add_parser("reindex", help="rewrite a bag whose recorder was killed as a complete one")
    q.add_argument("path")
    q.set_defaults(func=_cmd_bag)
    p = sub.add_parser("report", help="shift-quality tables (open vs closed loop) and figures of recorded runs")
    p.add_argument("paths", nargs="+", help="bag folders or sim output folders; two = open then closed loop")
    p.add_argument("--json", action="store_true", help="every number under stable keys")
    p.add_argument("--figures", help="write the figures of each shift under this folder")
    p.add_argument("--params", help="the plant's parameter YAML for every run (default: the one each run names)")
    p.set_defaults(func=_cmd_report)
    p = sub.add_parser("compare", help="every shift under open loop, PID and SMC on true, Thau and kalman torques: "
                                       "shift quality and estimator error side by side, figures (docs/smc.md)")
    p.add_argument("--out", help="output folder (default out/compare_TIME)")
    p.add_argument("--shifts", help="comma-separated, e.g. 1-2,3-2 (default all six)")
    p.add_argument("--noise", type=float, default=0.0, help="speed-sensor noise sigma, rad/s (sensors.speed_noise_sd)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="override the plant's truth (repeatable)")
    p.add_argument("--no-plots", action="store_true")
    p.set_defaults(func=_cmd_compare)
    p = sub.add_parser("reliability", help="reliability studies (docs/reliability.md)")
    rel = p.add_subparsers(dest="study", required=True)
    q = rel.add_parser("drivers", help="random throttle/A-F/spark drives through the plant: no NaN, no crash, "
                                       "the engine within its rev limit")
    q.add_argument("--runs", type=int, default=10000)
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--duration", type=float, default=4.0, help="s per run")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=_cmd_reliability)
    q = rel.add_parser("files", help="mutated scenario and parameter files: loaded and built, or one-line errors")
    q.add_argument("--runs", type=int, default=1000)
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--cli-every", type=int, default=25, help="every N-th file also through hm440 sim (0: none)")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=_cmd_reliability)
    q = rel.add_parser("faults", help="each kind of fault on one shift, scored (shift-12 PID by default)")
    q.add_argument("--scenario", default="shift-12")
    q.add_argument("--controller", default="pid")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=_cmd_reliability)
    p = sub.add_parser("study", help="Monte Carlo robustness study over parameters (docs/robustness.md)")
    p.add_argument("study", nargs="?", help="a study YAML, or a packaged study's name (seed-6.2, ...)")
    p.add_argument("--list", action="store_true", help="list the packaged studies")
    p.add_argument("--out", help="output folder (default out/study/NAME)")
    p.add_argument("--runs", type=int, help="override the study's number of runs")
    p.add_argument("--workers", type=int, help="local worker processes (default: every core)")
    p.add_argument("--scheduler", help="run on the Dask distributed scheduler at this address instead")
    p.add_argument("--resume", action="store_true", help="continue a killed study in --out without redoing runs")
    p.add_argument("--params", help="the parameter YAML the study samples around (default: the packaged one)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_study)
    p = sub.add_parser("tune", help="tune a controller's gains by optimisation on shift quality (docs/tuning.md)")
    p.add_argument("tune", nargs="?", help="a tune YAML, or a packaged tune's name (pid-1-2, pid-all)")
    p.add_argument("--list", action="store_true", help="list the packaged tunes")
    p.add_argument("--out", help="output folder (default out/tune/NAME)")
    p.add_argument("--trials", type=int, help="override the tune's number of trials")
    p.add_argument("--runs", type=int, help="override the samples per trial")
    p.add_argument("--workers", type=int, help="local worker processes (default: every core)")
    p.add_argument("--scheduler", help="run the samples on the Dask distributed scheduler at this address")
    p.add_argument("--resume", action="store_true", help="continue a killed tune in --out from its finished trials")
    p.add_argument("--params", help="the parameter YAML whose belief is tuned (default: the packaged one)")
    p.add_argument("--no-holdout", action="store_true", help="skip the held-out scoring")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_tune)
    p = sub.add_parser("warmup", help="compile the numba kernels this version of the sources lacks (setup does)")
    from hm440.warmup import ALL_GROUPS
    p.add_argument("--group", action="append", choices=ALL_GROUPS,
                   help="only this group (stack: what the nodes run; fused: the compiled loop; tools: what "
                        "hm440 bench and the physics validation compile, not warmed by default)")
    p.add_argument("--force", action="store_true", help="compile again even if the cache has them")
    p.set_defaults(func=_cmd_warmup)
    p = sub.add_parser("scenarios", help="list the named scenarios")
    p.set_defaults(func=_cmd_scenarios)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"hm440: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except FloatingPointError as exc:
        print(f"hm440: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except Exception as exc:     # noqa: BLE001 -- hm440's own failures, one line (WarmupError, LaunchError)
        from hm440.stack import LaunchError
        from hm440.warmup import WarmupError
        if not isinstance(exc, (WarmupError, LaunchError)):
            raise
        print(f"hm440: FAILED: {exc}", file=sys.stderr)
        return getattr(exc, "code", EXIT_FAILED)


if __name__ == "__main__":
    sys.exit(main())
