"""sensitivity_sweep: measure the output sensitivity S0 of each bearing channel (ISO 14839-3, thesis §5.3).

``sensitivity_sweep --profile P [--channels xa,xb,ya,yb,z] [--in-process] [--json out.json] [--plots DIR]
[--points N] [--f-min HZ] [--speed-hz HZ] [--tones-per-run K] [--keep-runs DIR]``

Steps the excitation frequency up to f_max = min(3 × rated speed, 2 kHz), measures |S0| and arg S0 per
channel, and reports each channel's peak and ISO zone next to the analytic S0 (amb_balancing.sensitivity),
with a Bode plot per channel (matplotlib Agg).

* ``--in-process``: stepped sine with the plant simulator and the controller core in this process
  (~18k steps/s; one point = settling max(60 ms, 2 periods) + whole periods ≥ max(40 ms, 3 periods)).
* graph mode (default): the graph runs ~600 steps/s, so a stepped sine (≈1500 steps a point) would take
  ~2.5 s of wall time per point and channel.  Instead each graph run (amb_common.harness) injects a *multi-sine* of
  K tones (Schroeder phases, amplitude per tone = safe amplitude / K) on one channel; the frequencies are
  rounded to multiples of f0 = 10 Hz so a 0.1 s window holds whole periods of every tone and the tones
  are orthogonal.  One run = 0.4 s levitation (starts centred) + 0.1 s settling + 0.1 s window = 7500 steps
  ≈ 13 s wall; 40 points and 5 channels with K = 8 take 25 runs ≈ 6 min.  S0 is reconstructed from the
  bag's amb/displacement: V2 = r − y_meas + d, S0 = 1 − Y/D (amb_controller.excitation); the controller
  gets the multi-sine as its ``excitation.*`` parameters.
"""
from __future__ import annotations

import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from amb_common.channels import CHANNELS, DISPLACEMENT_FIELDS

from amb_common.profiles import ProfileError, load_profile
from amb_common import cli
from amb_balancing import sensitivity as sens
from amb_plant.truth import add_truth_arguments, checked_plant_parameters, plant_overrides

GRAPH_F0_HZ = 10.0
GRAPH_LEVITATE_S = 0.4
GRAPH_SETTLE_S = 0.1


def graph_blocks(freqs_hz, tones_per_run: int, f0_hz: float = GRAPH_F0_HZ) -> list[list[float]]:
    """Round to multiples of f0, drop duplicates, and deal the tones into runs (interleaved, so each run
    spans the band and the tone spacing inside a run is wide)."""
    f = np.unique(np.maximum(1, np.round(np.asarray(freqs_hz) / f0_hz)) * f0_hz)
    n_runs = max(1, math.ceil(f.size / tones_per_run))
    return [f[i::n_runs].tolist() for i in range(n_runs)]


def measure_graph_block(profile_name: str, channel: str, freqs_hz: list[float], amplitude_m: float,
                        work_dir: Path, speed_hz: float = 0.0, timeout_s: float = 300.0,
                        plant_parameters=None) -> np.ndarray:
    """One graph run with a multi-sine on ``channel``; returns S0 at ``freqs_hz`` from the bag."""
    from amb_common import harness
    from amb_common.scenario import scenario_from_mapping
    from amb_controller.excitation import SineExcitation

    profile = load_profile(profile_name)
    fs = profile.control_rate_hz
    window_steps = int(round(fs / GRAPH_F0_HZ))
    start_s = GRAPH_LEVITATE_S
    duration_s = start_s + GRAPH_SETTLE_S + window_steps / fs + 0.01
    excitation = {'channel': channel, 'amplitude_m': float(amplitude_m),
                  'frequency_hz': [float(f) for f in freqs_hz], 'start_s': float(start_s)}
    tag = f'{channel}_{int(freqs_hz[0])}_{len(freqs_hz)}'
    run_dir = work_dir / tag
    bag = str(work_dir / f'{tag}_bag')
    sc = {'name': f'sensitivity_{tag}', 'profile': profile_name, 'duration_s': duration_s, 'seed': 1,
          'initial_state': 'centred',
          'disturbances': {'speed': {'times_s': [0.0], 'speeds_hz': [float(speed_hz)]}},
          'report': {'settle_within_s': 1.0}, 'controller': {'excitation': excitation},
          'plant': dict(plant_parameters or {})}
    scenario = scenario_from_mapping({'scenario': sc}, source=f'sensitivity_sweep {tag}')
    disp = harness.run(scenario, run_dir, bag=bag, timeout_s=timeout_s).check().bag_by_step(['amb/displacement'])
    steps = disp.steps
    y = np.asarray(disp['amb/displacement'][DISPLACEMENT_FIELDS[sens.channel_index(channel)]], dtype=float)
    first = int(round((start_s + GRAPH_SETTLE_S) * fs))
    sel = (steps >= first) & (steps < first + window_steps)
    if int(sel.sum()) != window_steps:
        raise RuntimeError(f'graph run {tag}: bag has {int(sel.sum())} of the {window_steps} window samples')
    ex = SineExcitation(fs, sens.channel_index(channel), amplitude_m, freqs_hz, int(round(start_s * fs)))
    n = steps[sel] - int(round(start_s * fs))          # excitation sample index (module excitation docstring)
    d = ex.value(n)
    orders = [int(round(f / GRAPH_F0_HZ)) for f in freqs_hz]
    s0 = sens.s0_from_displacement(y[sel], n, GRAPH_F0_HZ, orders, fs, d)
    if np.all(np.abs(s0 - 1.0) < 1e-6):
        raise RuntimeError(f'graph run {tag}: the displacement shows no response to the excitation')
    return s0


def measure_graph(profile_name: str, channel: str, freqs_hz, speed_hz: float = 0.0, tones_per_run: int = 8,
                  work_dir: Path | None = None, plant_parameters=None) -> sens.ChannelSweep:
    profile = load_profile(profile_name)
    work = Path(work_dir or tempfile.mkdtemp(prefix='amb-sensitivity-'))
    blocks = graph_blocks(freqs_hz, tones_per_run)
    all_f = sorted(f for b in blocks for f in b)
    amp = sens.safe_amplitude(profile, channel, all_f, speed_hz, n_tones=max(len(b) for b in blocks))
    got: dict[float, complex] = {}
    for block in blocks:
        for f, s in zip(block, measure_graph_block(profile_name, channel, block, amp, work, speed_hz,
                                                   plant_parameters=plant_parameters)):
            got[f] = s
    f = np.array(all_f)
    return sens.ChannelSweep(channel, f, np.array([got[x] for x in all_f]),
                             sens.analytic_s0(profile, f, speed_hz)[:, sens.channel_index(channel)], amp, 'graph')


def plot_channel(sweep: sens.ChannelSweep, profile, speed_hz: float, path: str) -> None:
    plt = cli.pyplot()
    f_fine = np.geomspace(max(1.0, sweep.freq_hz.min() / 2), sens.sweep_limit_hz(profile), 800)
    ana = sens.analytic_s0(profile, f_fine, speed_hz)[:, sens.channel_index(sweep.channel)]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a1.semilogx(f_fine, sens.db(ana), 'C0-', lw=1.2, label='analytic')
    a1.semilogx(sweep.freq_hz, sens.db(sweep.measured), 'C3o', ms=4, label=f'measured ({sweep.mode})')
    for name, limit in sens.ZONE_LIMITS_DB:
        a1.axhline(limit, color='0.6', lw=0.7, ls='--')
        a1.text(f_fine[0], limit, f' {name}|', va='bottom', fontsize=7, color='0.4')
    a1.set_ylabel('|S0| [dB]')
    a1.set_title(f'{profile.name} {sweep.channel}: peak {sweep.measured_peak_db:.2f} dB at '
                 f'{sweep.measured_peak_hz:.0f} Hz, zone {sens.zone(sweep.measured_peak_db)}')
    a1.grid(alpha=0.3, which='both')
    a1.legend()
    a2.semilogx(f_fine, np.degrees(np.angle(ana)), 'C0-', lw=1.2)
    a2.semilogx(sweep.freq_hz, np.degrees(np.angle(sweep.measured)), 'C3o', ms=4)
    a2.set_ylabel('arg S0 [deg]')
    a2.set_xlabel('frequency [Hz]')
    a2.grid(alpha=0.3, which='both')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@cli.command('sensitivity_sweep')
def main(argv=None) -> int:
    parser = cli.ArgumentParser(prog='sensitivity_sweep', description=__doc__.split('\n\n')[0])
    parser.add_argument('--profile', required=True, help='profile name or path')
    parser.add_argument('--channels', default='xa,xb,ya,yb,z', help='comma list of channels')
    parser.add_argument('--in-process', action='store_true', help='simulate in this process (no ROS graph)')
    parser.add_argument('--json', help='write the results to this JSON file')
    parser.add_argument('--plots', help='write a Bode plot per channel into this directory')
    parser.add_argument('--points', type=cli.positive_int, default=40,
                        help='log-spaced frequencies (plus the analytic peaks)')
    parser.add_argument('--f-min', type=cli.positive_float, default=10.0, help='lowest frequency [Hz]')
    parser.add_argument('--speed-hz', type=cli.non_negative_float, default=0.0,
                        help='rotor speed during the sweep [Hz]')
    parser.add_argument('--tones-per-run', type=cli.positive_int, default=8,
                        help='graph mode: tones of one multi-sine run')
    parser.add_argument('--keep-runs', help='graph mode: directory for run dirs and bags (default: a temp dir)')
    add_truth_arguments(parser)
    args = parser.parse_args(argv)
    profile = load_profile(args.profile)
    plant_parameters = checked_plant_parameters(profile, plant_overrides(args.truth, args.mismatch))
    channels = [c.strip().lower() for c in args.channels.split(',') if c.strip()]
    for c in channels:
        if c not in CHANNELS:
            raise ProfileError('--channels', f'unknown channel {c!r}; channels are {", ".join(CHANNELS)}')
    if args.points < 2 or not 0 < args.f_min < sens.sweep_limit_hz(profile):
        raise ProfileError('--points/--f-min', 'need >= 2 points and 0 < f_min < f_max')
    freqs = sens.sweep_frequencies(profile, args.points, args.f_min, args.speed_hz)
    analytic = sens.analytic_peaks(profile, args.speed_hz)
    from amb_common.harness import GraphInterrupted, GraphRunError
    sweeps = []
    for c in channels:
        if args.in_process:
            sweeps.append(sens.measure_in_process(profile, c, freqs, speed_hz=args.speed_hz,
                                                  plant_parameters=plant_parameters))
            continue
        try:
            sweeps.append(measure_graph(args.profile, c, freqs, args.speed_hz, args.tones_per_run,
                                        Path(args.keep_runs) if args.keep_runs else None, plant_parameters))
        except GraphInterrupted as stopped:
            print(f'sensitivity_sweep: {stopped} (logs in {stopped.result.run_dir})', file=sys.stderr)
            return stopped.exit_code
        except GraphRunError as error:
            print(f'sensitivity_sweep: {error}', file=sys.stderr)
            return error.result.exit_code
    f_max = sens.sweep_limit_hz(profile)
    print(f'# Output sensitivity S0 of {profile.name} (speed {args.speed_hz:g} Hz, 0 < f <= {f_max:g} Hz, '
          f'{"in-process" if args.in_process else "graph"})\n')
    print('| channel | analytic peak | zone | measured peak | zone | max |error| | amplitude |')
    print('| --- | --- | --- | --- | --- | --- | --- |')
    for s in sweeps:
        a = analytic[s.channel]
        e_db, e_deg = s.errors()
        print(f'| {s.channel} | {a["peak_db"]:.2f} dB @ {a["peak_hz"]:.0f} Hz | {a["zone"]} | '
              f'{s.measured_peak_db:.2f} dB @ {s.measured_peak_hz:.0f} Hz | {sens.zone(s.measured_peak_db)} | '
              f'{e_db:.3f} dB, {e_deg:.2f} deg | {s.amplitude_m * 1e6:.2f} um |')
    for s in sweeps:
        for note in s.notes:
            print(f'note ({s.channel}): {note}')
    radial = [s for s in sweeps if s.channel != 'z']
    if radial:
        worst = max(radial, key=lambda s: s.measured_peak_db)
        print(f'\nS0,max (radial) = {worst.measured_peak_db:.2f} dB on {worst.channel}: zone '
              f'{sens.zone(worst.measured_peak_db)}')
    if args.plots:
        os.makedirs(args.plots, exist_ok=True)
        for s in sweeps:
            path = os.path.join(args.plots, f'sensitivity_{profile.name}_{s.channel}.png')
            plot_channel(s, profile, args.speed_hz, path)
            print(f'plot: {path}')
    if args.json:
        cli.write_json(args.json, {'profile': profile.name, 'speed_hz': args.speed_hz, 'f_max_hz': f_max,
                                   'analytic': analytic, 'channels': [s.as_dict() for s in sweeps]})
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
