"""``hm440`` command line: ratios, sim, bench, scenarios."""
from __future__ import annotations

import argparse
import json
import os
import sys

from .config import ConfigError, load_params

EXIT_BAD_INPUT = 2


def _cmd_ratios(args) -> int:
    from .powertrain import Powertrain
    ratios = Powertrain(load_params(args.params)).ratios()
    if args.json:
        print(json.dumps(ratios, indent=2))
    else:
        for gear, value in ratios.items():
            print(f"{gear:>22}  {value: .4f}")
    return 0


def _cmd_sim(args) -> int:
    from .scenario import load_scenario
    from .simulate import run, write_outputs
    scenario = load_scenario(args.scenario)
    params = load_params(args.params)
    result = run(scenario, params)
    summ = write_outputs(result, args.out)
    figures = []
    if not args.no_plots:
        from .plots import write_figures
        figures = write_figures(result, args.out)
    speed = summ["vehicle_speed_at_second_km_h"]
    print(f"{scenario.name}: {scenario.duration:g} s simulated in {result.wall_integration_s:.2f} s "
          f"({summ['realtime_factor']:.0f}x real time); final vehicle speed "
          f"{summ['final']['vehicle_speed'] * 3.6:.1f} km/h")
    if "18" in speed:
        print(f"vehicle speed at 18 s: {speed['18']:.1f} km/h")
    print(f"wrote {os.path.join(args.out, 'trace.csv')}, summary.json"
          + (f" and {len(figures)} figures" if figures else ""))
    return 0


def _cmd_bench(args) -> int:
    from .bench import main
    return main(as_json=args.json, scenario=args.scenario)


def _cmd_scenarios(args) -> int:
    from .scenario import load_scenario, scenario_names
    for name in scenario_names():
        print(f"{name:16} {load_scenario(name).description.strip().splitlines()[0][:90]}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hm440", description="GM Hydramatic 440 powertrain simulator")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("ratios", help="gear ratios from the gear set's kinematic matrices")
    p.add_argument("--json", action="store_true")
    p.add_argument("--params", help="parameter YAML (default: the packaged hm440.yaml)")
    p.set_defaults(func=_cmd_ratios)
    p = sub.add_parser("sim", help="simulate a scenario (name or YAML path)")
    p.add_argument("scenario")
    p.add_argument("--out", required=True, help="output folder for trace.csv, summary.json, figures")
    p.add_argument("--params", help="parameter YAML (default: the packaged hm440.yaml)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=_cmd_sim)
    p = sub.add_parser("bench", help="real-time factor and where the time goes")
    p.add_argument("--json", action="store_true")
    p.add_argument("--scenario", default="seed-5.3")
    p.set_defaults(func=_cmd_bench)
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
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
