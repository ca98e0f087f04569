"""campaign: Monte-Carlo campaign over a rig's tolerances on Dask distributed (the command line).

    campaign balancing|suppression|speed|sensitivity|thesis --profile P --cases N --tolerance k_i=10% \\
        --tolerance k_x=10% --tolerance sensor_gain=5% --noise-m 1e-6 [--speed-hz F] \\
        [--calibration nominal|stiffness|response|measured] --seed S --json out.json [--plots DIR] \\
        [--scheduler tcp://HOST:PORT] [--workers N]

Default: a ``distributed.LocalCluster`` with one worker process per core (one thread each); ``--scheduler``
runs the same campaign on a running cluster.  A progress bar shows when stdout is a terminal; otherwise only
the final summary prints.  Exit code: 0 when every case ran ok, 1 when some failed (all are in the JSON
with their reason), 2 for a bad argument or an unreachable scheduler, 130 on SIGINT (the finished cases
are written).  What the cases run, the figures and the JSON: :mod:`amb_balancing.campaign`.
"""
from __future__ import annotations

import signal
import sys
import time

from amb_common import cli

from amb_balancing import campaign as cp

EXIT_INTERRUPTED = 128 + int(signal.SIGINT)


def build_parser() -> cli.ArgumentParser:
    ap = cli.ArgumentParser(prog='campaign', description=__doc__.split('\n')[0])
    ap.add_argument('kind', choices=cp.KINDS)
    ap.add_argument('--profile', required=True, help='profile name or path (the controller keeps it nominal)')
    ap.add_argument('--cases', type=cli.positive_int, required=True, help='number of rigs drawn')
    ap.add_argument('--tolerance', action='append', default=[], metavar='KEY=S%',
                    help='uniform ±S%% on a plant-truth value: k_i, k_x (per bearing), k_i_a, ..., sensor_gain '
                         '(per channel), mass, amp_bw or a scalar truth key (repeatable)')
    ap.add_argument('--noise-m', type=cli.non_negative_float, default=None,
                    help='white sensor noise rms on every channel [m] (default: the profile\'s)')
    ap.add_argument('--speed-hz', type=cli.positive_float, default=None,
                    help='balancing 250 Hz, suppression the scenario\'s, speed the rated speed (ramp end), '
                         'sensitivity 0 (default)')
    ap.add_argument('--calibration', choices=cp.CALIBRATIONS, default='measured',
                    help='balancing: what the identification uses (the nominal model or a measured one)')
    ap.add_argument('--method', choices=('zorc', 'notch'), default='zorc',
                    help='balancing: the zero-current plug-in of the identification (notch: the 1× alone)')
    ap.add_argument('--residual-ratio', type=cli.non_negative_float, default=30.0 / 90.0,
                    help="thesis: the rotor's own unbalance, its 1× displacement under the PID over that with the "
                         "Table 4.2 masses added (Fig 4.5: 30 µm / 90 µm)")
    ap.add_argument('--seed', type=cli.non_negative_int, default=0)
    ap.add_argument('--json', default=None, help='write every case and the summary here')
    ap.add_argument('--plots', default=None, help='write a histogram per figure into this directory')
    ap.add_argument('--scheduler', default=None, metavar='tcp://HOST:PORT', help='a running Dask scheduler')
    ap.add_argument('--workers', type=cli.positive_int, default=None,
                    help='LocalCluster worker processes (default: one per core)')
    ap.add_argument('--revolutions', type=cli.positive_int, default=None,
                    help='balancing: revolutions per capture (default: each capture extended until its 1× '
                         'standard error meets amb_balancing.capture_rule\'s target)')
    ap.add_argument('--methods', default=None, help="suppression: comma list (default: the scenario's)")
    ap.add_argument('--duration-s', type=cli.positive_float, default=None,
                    help="suppression: simulated time per method (default: the scenario's)")
    ap.add_argument('--from-hz', type=cli.non_negative_float, default=None,
                    help='speed: ramp start (default 0.8 × the end speed)')
    ap.add_argument('--rate-hz-s', type=cli.positive_float, default=20.0, help='speed: ramp rate')
    ap.add_argument('--hold-s', type=cli.positive_float, default=0.2, help='speed: hold at the end speed')
    ap.add_argument('--lead-s', type=cli.non_negative_float, default=1.5,
                    help='speed: hold the start speed this long first (the estimator locks)')
    ap.add_argument('--points', type=cli.positive_int, default=12, help='sensitivity: frequencies per channel')
    ap.add_argument('--channels', default=','.join(cp.CHANNELS), help='sensitivity: comma list of channels')
    return ap


def spec_from_args(args) -> cp.CampaignSpec:
    """The campaign of the arguments (raises CampaignError / ProfileError naming the bad one)."""
    tolerances = tuple(cp.parse_tolerance(t) for t in args.tolerance)
    methods = tuple(m.strip() for m in (args.methods or '').split(',') if m.strip())
    if args.methods is not None and not methods:
        raise cp.CampaignError('--methods: none given')
    channels = tuple(c.strip().lower() for c in args.channels.split(',') if c.strip())
    spec = cp.CampaignSpec(kind=args.kind, profile=args.profile, cases=args.cases, tolerances=tolerances,
                           noise_m=args.noise_m, speed_hz=args.speed_hz, calibration=args.calibration,
                           seed=args.seed, revolutions=args.revolutions, methods=methods,
                           duration_s=args.duration_s, from_hz=args.from_hz, rate_hz_s=args.rate_hz_s,
                           hold_s=args.hold_s, lead_s=args.lead_s, points=args.points, channels=channels,
                           residual_ratio=args.residual_ratio, method=args.method)
    cp.check_spec(spec)
    return spec


def _interrupt(signum, frame):
    raise KeyboardInterrupt(signal.Signals(signum).name)


@cli.command('campaign', cp.CampaignError)
def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.scheduler:      # before anything slow: an unreachable scheduler is known at once
        cp.check_reachable(args.scheduler)
    spec = spec_from_args(args)
    finished: list[dict] = []
    start = time.perf_counter()

    def keep(record: dict) -> None:
        """Each finished case goes into the JSON at once: a campaign stopped any way keeps what it ran."""
        finished.append(record)
        if args.json:
            cli.write_json(args.json, cp.CampaignResult(spec, finished, wall_s=time.perf_counter() - start).as_dict())

    # Ctrl-C and SIGTERM stop the campaign the same way, even when the shell started it with SIGINT ignored
    # (a background job): the finished cases are written, the workers closed
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)

    result = cp.run_campaign(spec, scheduler=args.scheduler, workers=args.workers, progress=sys.stdout.isatty(),
                             on_record=keep)      # a CampaignError (a case's bad input): one line, exit 2
    doc = result.as_dict()
    if args.json:
        cli.write_json(args.json, doc)
    if args.plots and doc['cases']:
        cp.plot_histograms(doc, args.plots)
    print('\n'.join(cp.summary_lines(doc)))
    if result.interrupted:
        print(f'campaign: interrupted after {len(doc["cases"])} of {spec.cases} cases'
              + (f' (written to {args.json})' if args.json else ''), file=sys.stderr)
        return EXIT_INTERRUPTED
    return 1 if doc['failed'] else 0


if __name__ == '__main__':
    sys.exit(main())
