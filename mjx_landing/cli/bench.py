"""``mjx-landing bench``: throughput of the walking scene (`mjx_landing.sim.bench`) over
doubling batch sizes, with its rows printed as a table and optionally saved as JSON."""

from __future__ import annotations

import argparse
import json

from mjx_landing.cli import common

__all__ = ["BATCHES", "QUICK_BATCHES", "QUICK_TICKS", "TICKS", "add_parser", "cmd_bench"]

#: Batch sizes timed by default (doubling stops early when throughput stops growing).
BATCHES = tuple(256 * 2**i for i in range(8))
#: ... and with ``--quick`` (a CPU).
QUICK_BATCHES = (4, 8)
#: Control ticks per timed run by default, and with ``--quick``; the physics-only
#: program runs twice as many physics steps (2 kHz physics under a 1 kHz controller).
TICKS = 2000
QUICK_TICKS = 300


def add_parser(subparsers) -> None:
    """Add the ``bench`` subcommand to ``subparsers``."""
    p = subparsers.add_parser("bench", help="throughput: MJX physics, full loop, MuJoCo C")
    p.add_argument("--quick", action="store_true", help="a short run for the CPU")
    p.add_argument(
        "--json", default=None, help="write the rows as JSON here (default: not written)"
    )
    p.add_argument(
        "--batch", type=int, nargs="+", default=None,
        help=f"batch sizes (default: {' '.join(map(str, QUICK_BATCHES))} with --quick, else "
        f"{' '.join(map(str, BATCHES))})",
    )  # fmt: skip
    p.add_argument(
        "--ticks", type=int, default=None,
        help=f"control ticks per timed run (default: {QUICK_TICKS} with --quick, else {TICKS})",
    )  # fmt: skip
    p.add_argument(
        "--warp", action="store_true",
        help="also time MJX's Warp implementation against its JAX one (physics only)",
    )  # fmt: skip
    p.add_argument(
        "--impl", default=None, metavar="jax,warp",
        help="the closed loop's MJX implementations to time at each batch size, in one run "
        "(default: the one --physics names, jax)",
    )  # fmt: skip
    p.add_argument(
        "--cpu-peer", type=int, default=None, metavar="TICKS",
        help="first run the closed loop on MuJoCo C on every core for TICKS control ticks "
        "each (JAX controller, and proxqp), and set every row against it",
    )  # fmt: skip
    p.add_argument(
        "--progress-cost", action="store_true",
        help="also time the loop without its progress callback (compiles it once more)",
    )  # fmt: skip
    p.add_argument(
        "--terrain-cost", action="store_true",
        help="time physics only on flat ground, exp2 and exp2_grid at the first --batch "
        "instead (what the tiles cost)",
    )  # fmt: skip
    p.add_argument(
        "--controller", default=None, metavar="K=V,...",
        help="wbc.WBCConfig fields, as table2's (default: WBCConfig's)",
    )  # fmt: skip
    p.add_argument(
        "--physics", default=None, metavar="K=V,...",
        help="solver caps and implementation, as table2's (default: 4 and 4, impl=jax)",
    )  # fmt: skip
    p.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    if args.batch is not None and any(b <= 0 for b in args.batch):
        return common.fail("--batch sizes must be positive integers.")
    wcfg = params = None
    from mjx_landing.campaign import settings
    from mjx_landing.errors import MjxLandingError

    try:
        if args.controller is not None:
            fields = settings.parse_fields(args.controller)
            wcfg = settings.controller_config(fields, "--controller")
        if args.physics is not None:
            params = settings.physics_params(settings.parse_fields(args.physics), "--physics")
    except MjxLandingError as e:
        return common.fail(str(e))
    from mjx_landing.sim import bench, physics

    impls = None
    if args.impl is not None:
        impls = tuple(x.strip() for x in args.impl.split(",") if x.strip())
        try:
            for impl in impls:
                physics.check_impl(impl)
        except MjxLandingError as e:
            return common.fail(str(e))
    if args.cpu_peer is not None and args.cpu_peer < 1:
        return common.fail("--cpu-peer needs a positive number of control ticks.")
    if args.warp and not bench.warp_available():
        return common.fail(
            "--warp needs MJX's Warp implementation: pip install warp-lang (a GPU build; "
            "it also runs, slowly, on the CPU), or leave --warp out."
        )
    batches = list(args.batch or (QUICK_BATCHES if args.quick else BATCHES))
    ticks = args.ticks or (QUICK_TICKS if args.quick else TICKS)
    if args.terrain_cost:
        rows = bench.terrain_cost(batches[0], ticks * 2, params=params)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=2)
        print(f"device: {common.device_kind()}; {ticks * 2} physics steps, zero torque")
        print(bench.terrain_cost_markdown(rows))
        return 0

    def save(rows):
        if args.json:
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=2)

    peer = None
    if args.cpu_peer:
        from mjx_landing.sim import cpu_peer

        peer = cpu_peer.measure(ticks=args.cpu_peer)
        print(cpu_peer.markdown(peer), flush=True)

    rows = bench.run(
        batches,
        ticks=ticks,
        physics_steps=ticks * 2,
        quick=args.quick,
        on_row=save,
        warp=args.warp,
        wcfg=wcfg,
        params=params,
        progress_cost=args.progress_cost,
        impls=impls,
        cpu_peer=peer,
    )
    if peer is not None:
        for r in rows:
            r["cpu_peer"] = peer
        save(rows)
    print(f"device: {rows[0]['device']}; horizon {ticks} control ticks ({ticks * 2} physics steps)")
    print(bench.markdown(rows))
    return 0
