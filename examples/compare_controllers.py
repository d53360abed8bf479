"""Two controllers on the same scenarios, and a plot of their stops.

    python examples/compare_controllers.py [--quick] [--out DIR]

Runs rule_based and pid_slip (estimated observations) through the scenario suite of
``tire-env compare`` and plots speed and slip against time for one scenario.
"""

import argparse
from pathlib import Path

from agents.evaluate import aggregate, compare, format_table


def main(argv=None) -> list:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one scenario, 50 km/h")
    ap.add_argument("--out", default="out/examples", help="where the plot goes")
    args = ap.parse_args(argv)
    surfaces = ["wet_asphalt"] if args.quick else ["wet_asphalt", "snow", "dry_asphalt->ice"]
    speeds = [50.0] if args.quick else [100.0, 50.0]
    controllers = ["rule_based", "pid_slip", "full_brake"]

    rows, traces = compare(controllers, surfaces, speeds, keep_traces=True, seed=0)
    print(format_table(aggregate(rows)))

    from tire_env._plotting import pyplot  # needs the [render] extra

    plt = pyplot()
    fig, (ax_v, ax_k) = plt.subplots(1, 2, figsize=(10, 3.5))
    scenario = (surfaces[0], speeds[0], "estimated")
    for c in controllers:
        tr = traces[(c, *scenario)]
        ax_v.plot(tr["t"], tr["v"], label=c)
        ax_k.plot(tr["t"], tr["slip"], label=c)
    ax_v.set(xlabel="t [s]", ylabel="speed [m/s]", title=f"{scenario[0]}, {scenario[1]:g} km/h")
    ax_k.set(xlabel="t [s]", ylabel="slip κ [-]", ylim=(-1.05, 0.05))
    ax_v.legend()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "compare_controllers.png", dpi=80, bbox_inches="tight")
    plt.close(fig)
    print(f"wrote {out / 'compare_controllers.png'}")

    by = {(r["controller"], r["surface"], r.get("initial_speed_kmh", r.get("initial_speed"))): r
          for r in rows}
    for s in surfaces:
        for v in speeds:
            # an ABS stops shorter than a locked wheel on these roads
            assert by[("pid_slip", s, v)]["stopping_distance_m"] < \
                by[("full_brake", s, v)]["stopping_distance_m"], (s, v)
    return rows


if __name__ == "__main__":
    main()
