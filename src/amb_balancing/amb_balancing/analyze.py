"""analyze: offline synchronous analysis of AMB bags (harmonics, RMS, loss proxy, orbits).

CLI::

    analyze <bag> [--window t0:t1 | all] [--compare <bag2> | --compare-window t0:t1]
            [--harmonics 1,3,5,7] [--resistance 1.0] [--json out.json] [--plots dir]
            [--waterfall] [--profile P] [--report report.md]

Without ``--window`` the tables and the plots use the same window: the steady part of the run (the final
constant-speed stretch after the last plant event, :func:`views.steady_window`); ``--window all`` takes
the whole bag. When the speed varies in the window (a run-up), or with ``--waterfall``, ``--plots`` adds
a waterfall and a Campbell diagram per signal and plane, with the nominal model's closed-loop modes of
the profile (``--profile``, else the profile the run used, read from ``<bag>.run/plant_node.params.yaml``).

Library (used by compare_suppression, balance_scenario, ...)::

    from amb_balancing.analyze import analyze_bag, compare
    res = analyze_bag('runs/run1', window=(2.0, 4.0), harmonics=(1, 3))
    res['signals']['displacement']['xa']['harmonics']['1']['amplitude']    # [m]

Conventions
-----------
* Time is simulation time t = step / control_rate_hz [s]; the control rate is taken from the
  header stamps (median stamp increment per step), or ``control_rate_hz`` if given.
* Windows are [t0, t1) in seconds; the analysed samples are the largest whole number of rotor
  revolutions inside the window (harmonics.whole_revolutions), θ = angle_rad + 2π·revolutions.
* Channels in CONVENTIONS order xa, xb, ya, yb, z (displacement: x_sA, x_sB, y_sA, y_sB, z).
* Phasors a·e^{jφ} of a·cos(kθ + φ); ``phase_rad`` = φ. Currents also in dB re 1 A.
* ``ac_loss_proxy_w`` = Σ R·mean(i_ac²) over the 5 channels (a copper-loss *proxy*, R = 1 Ω default).
* Orbit radius = max |(x, y) − mean| of the AC orbit at sensor plane A (x_sA, y_sA) and B.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from amb_common.profiles import ProfileError

from amb_common import bag_io
from amb_common.angle_sensing import sensed_from_columns
from amb_common.channels import CHANNELS, CURRENT_FIELDS, DISPLACEMENT_FIELDS
from amb_common import cli
from amb_balancing import harmonics as hm
from amb_balancing import views
from amb_balancing.bag_data import aligned, parse_window

SIGNALS = {
    # group: (topic, field names in channel order, unit, is_current)
    'displacement': ('amb/displacement', DISPLACEMENT_FIELDS, 'm', False),
    'true_displacement': ('amb/true_displacement', DISPLACEMENT_FIELDS, 'm', False),
    'coil_currents': ('amb/coil_currents', CURRENT_FIELDS, 'A', True),
    'current_command': ('amb/current_command', CURRENT_FIELDS, 'A', True),
}
TOPICS = ('amb/rotor_angle', 'amb/plant_events') + tuple(v[0] for v in SIGNALS.values())


def describe_window(t0: float | None, t1: float | None) -> str:
    """A requested window in words: 'the whole bag', 'the window from 1.5 s on', 'the window 1.5-2 s'."""
    if t0 is None and t1 is None:
        return 'the whole bag'
    if t1 is None:
        return f'the window from {t0:g} s on'
    if t0 is None:
        return f'the window up to {t1:g} s'
    return f'the window {t0:g}-{t1:g} s'


def window_argument(text: str) -> str:
    """--window, checked where it is parsed (parse_window reads it again once the bag is loaded)."""
    parse_window(text)
    return text


def _control_rate(steps: np.ndarray, stamps: np.ndarray) -> float:
    ds = np.diff(steps.astype(np.int64))
    dt = np.diff(stamps)
    ok = (ds > 0) & (dt > 0)
    if not np.any(ok):
        raise bag_io.BagError('cannot determine the control rate: header stamps do not advance '
                              '(give control_rate_hz)')
    return float(1.0 / np.median(dt[ok] / ds[ok]))


def load(path: str | Path, progress: bool = True) -> dict[str, bag_io.TopicData]:
    """read_bag() of the topics the analysis uses (rotor angle and displacement required)."""
    return bag_io.read_bag(path, topics=TOPICS, required=('amb/rotor_angle', 'amb/displacement'),
                           progress=progress)


def event_times(data: dict[str, bag_io.TopicData], fs: float) -> list[float]:
    """Times [s] of the plant's events (touchdown, lift-off, mass change, ...) recorded in the bag."""
    ev = data.get('amb/plant_events')
    if ev is None or len(ev) == 0:
        return []
    return sorted(float(k) / fs for k in np.asarray(ev['step'], dtype=float))


def default_window(data: dict[str, bag_io.TopicData], control_rate_hz: float | None = None
                   ) -> tuple[tuple[float | None, float | None] | None, str]:
    """(window, description) of the steady part of the run, or (None, 'whole bag ...') if there is none."""
    ra = data['amb/rotor_angle']
    order = np.argsort(ra['step'].astype(np.int64), kind='stable')
    steps = ra['step'].astype(np.int64)[order]
    fs = control_rate_hz or _control_rate(steps, ra['stamp'][order])
    t = steps / fs
    speed = sensed_from_columns(ra, order, fs)[1]
    # a sensed speed steps by its quantum (amb_common.angle_sensing): 1.5 x the largest step in the last 0.1 s
    # (a sensor's resolution; 0 for the ideal sensor, whose speed is the plant's)
    tail = speed[t >= t[-1] - 0.1] if t.size else speed
    resolution = 1.5 * float(np.max(np.abs(np.diff(tail)))) if tail.size > 1 and 'sensor_kind' in ra and \
        np.any(np.asarray(ra['sensor_kind']) != 0) else 0.0
    steady = views.steady_window(t, speed, event_times(data, fs), resolution_hz=resolution)
    if steady is None:
        return None, 'whole bag (the speed is never steady: read the waterfall)'
    return steady, f'steady part {steady[0]:.4f}–{steady[1]:.4f} s (constant speed, after the last event)'


def analyze_data(data: dict[str, bag_io.TopicData], window: tuple[float | None, float | None] | None = None,
                 harmonics: Sequence[int] = (1, 3, 5, 7), resistance_ohm: float = 1.0,
                 control_rate_hz: float | None = None, keep_series: bool = False,
                 source: str = '') -> dict[str, Any]:
    """Analysis of already loaded bag data (see :func:`analyze_bag`)."""
    orders = tuple(int(k) for k in harmonics)
    ra = data['amb/rotor_angle']
    steps_all = ra['step'].astype(np.int64)
    order = np.argsort(steps_all, kind='stable')
    steps_all = steps_all[order]
    fs = control_rate_hz or _control_rate(steps_all, ra['stamp'][order])
    # the angle as the rig's sensor gives it (amb_common.angle_sensing), not the plant's
    theta_all, speed_all = sensed_from_columns(ra, order, fs)
    t_all = steps_all / fs
    t0, t1 = window if window is not None else (None, None)
    i0 = 0 if t0 is None else int(np.searchsorted(t_all, t0, side='left'))
    i1 = len(t_all) if t1 is None else int(np.searchsorted(t_all, t1, side='left'))
    sl = hm.whole_revolutions(theta_all, i0, i1)
    if sl.stop - sl.start < 4 * len(orders) + 4:
        raise bag_io.BagError(f'{source}: {describe_window(t0, t1)} holds less than one whole revolution '
                              f'(bag spans {t_all[0]:.4f}..{t_all[-1]:.4f} s)')
    steps = steps_all[sl]
    theta = theta_all[sl]
    t = t_all[sl]
    speed = speed_all[sl]
    res: dict[str, Any] = {
        'bag': source, 'harmonics': list(orders), 'control_rate_hz': fs,
        'window_s': [float(t[0]), float(t[-1] + 1.0 / fs)], 'requested_window_s': [t0, t1],
        'n_samples': int(len(steps)), 'revolutions': float((theta[-1] - theta[0]) / (2 * np.pi)),
        'speed_hz_mean': float(np.mean(speed)),
        'speed_hz_from_angle': float((theta[-1] - theta[0]) / (2 * np.pi) / max(t[-1] - t[0], 1e-12)),
        'resistance_ohm': resistance_ohm, 'signals': {}, 'ac_loss_proxy_w': {}, 'orbit': {},
    }
    series: dict[str, Any] = {'t': t, 'theta': theta, 'fs': fs, 'speed_hz': speed}
    for group, (topic, fields, unit, is_current) in SIGNALS.items():
        y = aligned(data, topic, fields, steps)
        if y is None:
            continue
        good = np.all(np.isfinite(y), axis=1)
        missing = int(np.count_nonzero(~good))
        if np.count_nonzero(good) < 4 * len(orders) + 4:
            continue
        yg, thg = y[good], theta[good]
        fit = hm.fit_harmonics(yg, thg, orders)
        rms_tot = hm.rms(yg)
        rms_ac = hm.rms(yg, remove_mean=True)
        g: dict[str, Any] = {'topic': topic, 'unit': unit, 'missing_steps': missing}
        for c, ch in enumerate(CHANNELS):
            hd = {}
            for j, k in enumerate(orders):
                a = complex(fit.phasor[j, c])
                e = {'amplitude': abs(a), 'phase_rad': math.atan2(a.imag, a.real),
                     'stderr': float(fit.stderr[j, c])}
                if is_current:
                    e['db'] = float(hm.db(abs(a), 1.0))
                hd[str(k)] = e
            g[ch] = {'mean': float(fit.offset[c]), 'rms': float(rms_tot[c]), 'rms_ac': float(rms_ac[c]),
                     'residual_rms': float(fit.residual_rms[c]), 'harmonics': hd,
                     'has_signal': views.has_signal(yg[:, c])}
        res['signals'][group] = g
        if is_current:
            res['ac_loss_proxy_w'][group] = hm.ac_loss_proxy(yg, resistance_ohm)
        else:
            orb = {}
            for plane, (ix, iy) in (('A', (0, 2)), ('B', (1, 3))):
                _, _, r = hm.orbit(yg[:, ix], yg[:, iy])
                ex, ey = hm.sync_orbit(complex(fit.phasor[0, ix]), complex(fit.phasor[0, iy]))
                orb[plane] = {'max_radius_m': r, f'{orders[0]}x_max_radius_m': float(np.max(np.hypot(ex, ey)))}
            res['orbit'][group] = orb
        if keep_series:
            series[group] = (yg, thg, t[good], fit)
    if keep_series:
        res['_series'] = series
    return res


def analyze_bag(path: str | Path, window: tuple[float | None, float | None] | None = None,
                harmonics: Sequence[int] = (1, 3, 5, 7), resistance_ohm: float = 1.0,
                control_rate_hz: float | None = None, keep_series: bool = False,
                data: dict[str, bag_io.TopicData] | None = None, progress: bool = True) -> dict[str, Any]:
    """Analyse one bag (or a time window of it); returns a JSON-serialisable dict.

    Keys: bag, harmonics, control_rate_hz, window_s (actual, whole revolutions), n_samples,
    revolutions, speed_hz_mean, signals[group][channel] = {mean, rms, rms_ac, residual_rms,
    harmonics[str(k)] = {amplitude, phase_rad, stderr[, db]}}, ac_loss_proxy_w[group],
    orbit[group][plane] = {max_radius_m, 1x_max_radius_m}. Groups: displacement,
    true_displacement, coil_currents, current_command (those present). ``data``: reuse an already
    loaded bag (:func:`load`). ``keep_series`` adds a non-JSON ``_series`` entry for plotting.
    """
    if data is None:
        data = load(path, progress=progress)
    return analyze_data(data, window, harmonics, resistance_ohm, control_rate_hz, keep_series,
                        str(path))


def compare(before: dict[str, Any], after: dict[str, Any]) -> dict[str, Any]:
    """Per group/channel/order: amplitude before, after and change in dB (after/before)."""
    out: dict[str, Any] = {'before': before.get('bag'), 'after': after.get('bag'),
                           'before_window_s': before['window_s'], 'after_window_s': after['window_s'],
                           'signals': {}, 'ac_loss_proxy_w': {}, 'orbit': {}}
    for g, sb in before['signals'].items():
        sa = after['signals'].get(g)
        if sa is None:
            continue
        gd = {}
        for ch in CHANNELS:
            cd = {'rms_ac': [sb[ch]['rms_ac'], sa[ch]['rms_ac'],
                             float(hm.db(sa[ch]['rms_ac'] / max(sb[ch]['rms_ac'], 1e-300)))]}
            for k, eb in sb[ch]['harmonics'].items():
                ea = sa[ch]['harmonics'].get(k)
                if ea is None:
                    continue
                cd[k] = {'before': eb['amplitude'], 'after': ea['amplitude'],
                         'change_db': float(hm.db(ea['amplitude'] / max(eb['amplitude'], 1e-300)))}
            gd[ch] = cd
        out['signals'][g] = gd
    for g, vb in before['ac_loss_proxy_w'].items():
        if g in after['ac_loss_proxy_w']:
            va = after['ac_loss_proxy_w'][g]
            out['ac_loss_proxy_w'][g] = [vb, va, float(10 * np.log10(max(va, 1e-300) / max(vb, 1e-300)))]
    for g, ob in before['orbit'].items():
        if g in after['orbit']:
            out['orbit'][g] = {p: [ob[p]['max_radius_m'], after['orbit'][g][p]['max_radius_m']]
                               for p in ob}
    return out


# ------------------------------------------------------------------------------------- reporting
def _fmt(v: float) -> str:
    return f'{v:.4g}'


def markdown(res: dict[str, Any]) -> str:
    orders = res['harmonics']
    kind = f" ({res['window_kind']})" if res.get('window_kind') else ''
    lines = [f"## {res['bag']}  window {res['window_s'][0]:.4f}–{res['window_s'][1]:.4f} s{kind}",
             '',
             f"{res['n_samples']} samples, {res['revolutions']:.2f} rev, control rate "
             f"{res['control_rate_hz']:.6g} Hz, speed {res['speed_hz_mean']:.6g} Hz", '']
    for g, sd in res['signals'].items():
        cur = sd['unit'] == 'A'
        head = ['ch', f"RMS ac [{sd['unit']}]"] + [
            f'{k}X amp [{sd["unit"]}]' + (' (dB re 1 A)' if cur else '') + f' | {k}X phase [deg]'
            for k in orders]
        lines += [f"### {g} ({sd['topic']})", '', '| ' + ' | '.join(head) + ' |',
                  '|' + '---|' * (2 + 2 * len(orders))]
        for ch in CHANNELS:
            c = sd[ch]
            if not c.get('has_signal', True):
                lines.append('| ' + ' | '.join([ch, 'no signal'] + ['—', '—'] * len(orders)) + ' |')
                continue
            cells = [ch, _fmt(c['rms_ac'])]
            for k in orders:
                e = c['harmonics'][str(k)]
                amp = _fmt(e['amplitude']) + (f" ({e['db']:.1f})" if cur else '')
                cells += [amp, f"{math.degrees(e['phase_rad']):.1f}"]
            lines.append('| ' + ' | '.join(cells) + ' |')
        lines.append('')
    if res['ac_loss_proxy_w']:
        lines += ['| AC loss proxy Σ R·i_ac² | W (R = %g Ω) |' % res['resistance_ohm'], '|---|---|']
        lines += [f'| {g} | {_fmt(v)} |' for g, v in res['ac_loss_proxy_w'].items()] + ['']
    if res['orbit']:
        lines += ['| orbit | plane A max radius [m] | plane B max radius [m] |', '|---|---|---|']
        lines += [f"| {g} | {_fmt(o['A']['max_radius_m'])} | {_fmt(o['B']['max_radius_m'])} |"
                  for g, o in res['orbit'].items()] + ['']
    return '\n'.join(lines)


def markdown_compare(cmp: dict[str, Any], orders: Sequence[int]) -> str:
    lines = [f"## before/after: {cmp['before']} {cmp['before_window_s'][0]:.3f}–"
             f"{cmp['before_window_s'][1]:.3f} s → {cmp['after']} {cmp['after_window_s'][0]:.3f}–"
             f"{cmp['after_window_s'][1]:.3f} s", '']
    for g, gd in cmp['signals'].items():
        lines += [f'### {g}', '', '| ch | quantity | before | after | change [dB] |', '|---|---|---|---|---|']
        for ch, cd in gd.items():
            b, a, d = cd['rms_ac']
            lines.append(f'| {ch} | RMS ac | {_fmt(b)} | {_fmt(a)} | {d:+.1f} |')
            for k in orders:
                e = cd.get(str(k))
                if e:
                    lines.append(f"| {ch} | {k}X | {_fmt(e['before'])} | {_fmt(e['after'])} | "
                                 f"{e['change_db']:+.1f} |")
        lines.append('')
    if cmp['ac_loss_proxy_w']:
        lines += ['| AC loss proxy | before [W] | after [W] | change [dB] |', '|---|---|---|---|']
        lines += [f'| {g} | {_fmt(b)} | {_fmt(a)} | {d:+.1f} |'
                  for g, (b, a, d) in cmp['ac_loss_proxy_w'].items()] + ['']
    if cmp['orbit']:
        lines += ['| orbit max radius [m] | plane | before | after |', '|---|---|---|---|']
        for g, o in cmp['orbit'].items():
            for p, (b, a) in o.items():
                lines.append(f'| {g} | {p} | {_fmt(b)} | {_fmt(a)} |')
        lines.append('')
    return '\n'.join(lines)


#: plant event kinds (amb_interfaces/msg/PlantEvent) that start a transient orbit: touchdown, lift-off
TRANSIENT_EVENTS = {1: 'touchdown', 2: 'lift-off'}


def transient_events(data: dict[str, bag_io.TopicData], fs: float) -> list[tuple[float, str]]:
    """(time [s], name) of every touchdown and lift-off in the bag."""
    ev = data.get('amb/plant_events')
    if ev is None or len(ev) == 0:
        return []
    out = [(float(k) / fs, TRANSIENT_EVENTS[int(kind)])
           for k, kind in zip(np.asarray(ev['step'], dtype=float), ev['kind']) if int(kind) in TRANSIENT_EVENTS]
    return sorted(out)


def profile_for_bag(bag: str | Path, name_or_path: str | None = None):
    """The profile given, else the one the run used (``<bag>.run/plant_node.params.yaml``), else None."""
    from amb_common.profiles import load_profile, profile_from_parameters, read_parameter_file

    if name_or_path:
        return load_profile(name_or_path)
    params = Path(str(bag).rstrip('/') + '.run') / 'plant_node.params.yaml'
    if not params.is_file():
        return None
    try:
        return profile_from_parameters(read_parameter_file(str(params)), source=str(params))
    except ProfileError:
        return None


def _speed_varies(speed_hz: np.ndarray, tolerance_hz: float = 1.0) -> bool:
    return bool(np.ptp(np.asarray(speed_hz, dtype=float)) > tolerance_hz) if len(speed_hz) else False


def _no_signal_note(ax) -> None:
    ax.text(0.5, 0.5, 'no signal', transform=ax.transAxes, ha='center', va='center', color='0.4')


def plots(results: Sequence[dict[str, Any]], labels: Sequence[str], outdir: str | Path,
          full: dict[str, Any] | None = None, profile=None, waterfall: bool | None = None,
          events: Sequence[tuple[float, str]] = ()) -> list[Path]:
    """PNG plots of the analysed window(s); results need keep_series=True.

    Spectra, orbits and harmonic bars show each result's window (the tables' window). ``full`` (the
    whole bag, keep_series=True) feeds the transient orbit panel around the first touchdown/lift-off in
    ``events`` and the waterfall/Campbell views, drawn when ``waterfall`` is True or, with None, when the
    speed varies in the first result's window. ``profile`` adds the backup-clearance circle and the
    nominal model's modes.
    """
    plt = cli.pyplot()
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    legend = any(labels)
    # spectra of the window, channels without signal marked as such
    for g in ('displacement', 'coil_currents'):
        if not all(g in r['_series'] for r in results):
            continue
        fig, axes = plt.subplots(5, 1, figsize=(9, 11), sharex=True)
        for r, lab in zip(results, labels):
            y, _, _, _ = r['_series'][g]
            f, d = hm.spectrum_db(y, r['control_rate_hz'])
            for c, ax in enumerate(axes):
                if r['signals'][g][CHANNELS[c]]['has_signal']:
                    ax.plot(f, d[:, c], lw=0.7, label=lab or None)
        for c, ax in enumerate(axes):
            if not any(r['signals'][g][CHANNELS[c]]['has_signal'] for r in results):
                _no_signal_note(ax)
            ax.set_ylabel(f'{CHANNELS[c]} [dB re 1 {"A" if g == "coil_currents" else "m"}]')
            ax.grid(True, alpha=0.3)
        if legend:
            axes[0].legend(loc='upper right')
        axes[-1].set_xlabel('frequency [Hz]')
        w = results[0]['window_s']
        fig.suptitle(f'{g} amplitude spectrum (Hann), window {w[0]:.3f}–{w[1]:.3f} s')
        p = out / f'spectrum_{g}.png'
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)
    files.append(_plot_orbits(plt, results, labels, out, full, profile, events))
    # harmonic bars (channels without signal get no bar)
    orders = results[0]['harmonics']
    for g in ('displacement', 'coil_currents'):
        if not all(g in r['signals'] for r in results):
            continue
        fig, axes = plt.subplots(1, len(orders), figsize=(3.2 * len(orders), 4), squeeze=False)
        w = 0.8 / len(results)
        for j, k in enumerate(orders):
            ax = axes[0, j]
            shown = []
            for n, (r, lab) in enumerate(zip(results, labels)):
                amps = [r['signals'][g][ch]['harmonics'][str(k)]['amplitude']
                        if r['signals'][g][ch]['has_signal'] else np.nan for ch in CHANNELS]
                ax.bar(np.arange(5) + n * w, amps, w, label=lab or None)
                shown.extend(a for a in amps if np.isfinite(a) and a > 0.0)
            ax.set_xticks(np.arange(5) + 0.4 - w / 2, CHANNELS)
            ax.set_title(f'{k}X')
            # a log axis only where the bars span a range (equal bars give it no height: matplotlib warns)
            if shown and max(shown) > 2.0 * min(shown):
                ax.set_yscale('log')
        axes[0, 0].set_ylabel(f'{g} amplitude [{results[0]["signals"][g]["unit"]}]')
        if legend:
            axes[0, 0].legend(fontsize=7)
        fig.tight_layout()
        p = out / f'harmonics_{g}.png'
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)
    if waterfall is None:
        waterfall = _speed_varies(results[0]['_series']['speed_hz'])
    if waterfall:
        # the window's run-up if it has one, else the whole bag's (an explicit --waterfall on a steady window)
        varies = _speed_varies(results[0]['_series']['speed_hz'])
        source = results[0] if varies or full is None else full
        files += _plot_waterfalls(plt, source, out, profile)
    return files


def _plot_orbits(plt, results, labels, out: Path, full, profile, events) -> Path:
    transient = None
    if full is not None and events:
        # the lift-off if the run has one, else the first drop onto the backup bearing
        t_full = full['_series']['t']
        lift = [e for e in events if e[1] == 'lift-off']
        when, what = (lift or list(events))[0]
        span = views.event_window([when], float(t_full[0]), float(t_full[-1]))
        if span is not None:
            transient = (span, what)
    ncols = 2 if transient is None else 4
    fig, axes = plt.subplots(1, ncols, figsize=(5 * ncols, 5), squeeze=False)
    axes = axes[0]
    clearance_um = profile.backup_clearance_m * 1e6 if profile is not None else None
    for r, lab in zip(results, labels):
        for g, ls in (('displacement', '-'), ('true_displacement', '--')):
            if g not in r['_series']:
                continue
            y = r['_series'][g][0]
            for ax, (ix, iy), plane in zip(axes[:2], ((0, 2), (1, 3)), 'AB'):
                ax.plot(y[:, ix] * 1e6, y[:, iy] * 1e6, ls, lw=0.5, label=f'{lab} {g}'.strip())
                w = r['window_s']
                ax.set_title(f'orbit, sensor plane {plane}, {w[0]:.3f}–{w[1]:.3f} s')
    if transient is not None:
        (t0, t1), what = transient
        for g, ls in (('displacement', '-'), ('true_displacement', '--')):
            if g not in full['_series']:
                continue
            y, _, tg, _ = full['_series'][g]
            sel = (tg >= t0) & (tg < t1)
            for ax, (ix, iy), plane in zip(axes[2:], ((0, 2), (1, 3)), 'AB'):
                ax.plot(y[sel, ix] * 1e6, y[sel, iy] * 1e6, ls, lw=0.6, label=g)
                ax.set_title(f'{what}, sensor plane {plane}, {t0:.3f}–{t1:.3f} s')
    for n, ax in enumerate(axes):
        if clearance_um is not None:
            phi = np.linspace(0, 2 * np.pi, 361)
            reach = max((float(np.max(np.hypot(*line.get_data()))) for line in ax.get_lines()), default=0.0)
            if n < 2 and 0 < reach < 0.2 * clearance_um:
                # a levitated orbit is a few µm in a 250 µm clearance: zoom to the orbit, state the circle
                lim = 1.3 * reach
                ax.set_xlim(-lim, lim)
                ax.set_ylim(-lim, lim)
                ax.text(0.02, 0.02, f'backup clearance {clearance_um:.0f} µm = {clearance_um / reach:.0f}× '
                        'this orbit (off scale)', transform=ax.transAxes, fontsize=7)
            else:
                ax.plot(clearance_um * np.cos(phi), clearance_um * np.sin(phi), 'k:', lw=0.8,
                        label=f'backup clearance {clearance_um:.0f} µm')
        ax.set_aspect('equal', 'box' if n < 2 and ax.get_autoscale_on() is False else 'datalim')
        ax.set_xlabel('x [µm]')
        ax.set_ylabel('y [µm]')
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc='upper right')
    fig.tight_layout()
    p = out / 'orbits.png'
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def _plot_waterfalls(plt, res: dict[str, Any], out: Path, profile) -> list[Path]:
    series = res['_series']
    fs = res['control_rate_hz']
    files = []
    modes = None
    for g in ('displacement', 'coil_currents'):
        if g not in series:
            continue
        y, _, tg, _ = series[g]
        speed = np.interp(tg, series['t'], series['speed_hz'])
        frame_s = min(0.1, 0.25 * (tg[-1] - tg[0]))
        wf = views.waterfall(y[:, :4], tg, speed, fs, frame_s=frame_s)
        unit = 'A' if g == 'coil_currents' else 'm'
        f_max = min(fs / 2, max(8.0 * float(np.max(speed)), 200.0))
        if modes is None and profile is not None:
            grid = np.linspace(float(np.min(speed)), float(np.max(speed)), 25)
            modes = views.campbell_modes(profile, grid, max_frequency_hz=f_max)
        fig_w, ax_w = plt.subplots(1, 2, figsize=(12, 5), squeeze=False)
        fig_c, ax_c = plt.subplots(1, 2, figsize=(12, 5), squeeze=False)
        for col, (c, plane) in enumerate(((0, 'A'), (1, 'B'))):
            keep = wf.frequency_hz <= f_max
            if not views.has_signal(y[:, c]):
                _no_signal_note(ax_w[0, col])
                _no_signal_note(ax_c[0, col])
                continue
            amp_db = hm.db(wf.amplitude[:, keep, c])
            # waterfall: spectrum against speed, frames stacked in time order
            ax = ax_w[0, col]
            mesh = ax.pcolormesh(wf.frequency_hz[keep], np.arange(len(wf.speed_hz)), amp_db, shading='nearest',
                                 vmin=np.max(amp_db) - 80, vmax=np.max(amp_db))
            ticks = np.linspace(0, len(wf.speed_hz) - 1, min(6, len(wf.speed_hz))).astype(int)
            ax.set_yticks(ticks, [f'{wf.speed_hz[i]:.0f}' for i in ticks])
            ax.set_xlabel('frequency [Hz]')
            ax.set_ylabel('rotor speed of the frame [Hz]')
            ax.set_title(f'waterfall, {CHANNELS[c]} (plane {plane})')
            fig_w.colorbar(mesh, ax=ax, label=f'dB re 1 {unit}')
            # Campbell: speed on x, frequency on y, order lines and the model's modes over the levels
            ax = ax_c[0, col]
            levels = {'vmin': np.max(amp_db) - 60, 'vmax': np.max(amp_db), 'cmap': 'viridis'}
            if np.all(np.diff(wf.speed_hz) >= 0):         # a run-up (with holds): a filled map, one column a speed
                speeds, last = np.unique(wf.speed_hz[::-1], return_index=True)
                frames = len(wf.speed_hz) - 1 - last
                mesh = ax.pcolormesh(speeds, wf.frequency_hz[keep], amp_db[frames].T, shading='nearest', **levels)
            else:                                          # speed back and forth: one dot per frame and bin
                mesh = ax.scatter(np.repeat(wf.speed_hz, keep.sum()), np.tile(wf.frequency_hz[keep], len(wf.speed_hz)),
                                  c=amp_db.ravel(), s=4, **levels)
            omega = np.linspace(float(np.min(speed)), float(np.max(speed)), 50)
            for k in res['harmonics']:
                ax.plot(omega, k * omega, 'w-', lw=0.8)
                ax.annotate(f'{k}×', (omega[-1], min(k * omega[-1], f_max)), color='k', fontsize=7)
            if modes is not None:
                for m in range(modes.frequency_hz.shape[1]):
                    fwd = modes.forward[:, m]
                    f_m = modes.frequency_hz[:, m]
                    ax.plot(modes.speed_hz[fwd], f_m[fwd], 'r^', ms=5)
                    ax.plot(modes.speed_hz[~fwd], f_m[~fwd], 'cv', ms=5)
                ax.plot([], [], 'r^', label='model mode, forward')
                ax.plot([], [], 'cv', label='model mode, backward')
                ax.legend(fontsize=7, loc='upper left')
            ax.set_ylim(0, f_max)
            ax.set_xlabel('rotor speed [Hz]')
            ax.set_ylabel('frequency [Hz]')
            ax.set_title(f'Campbell diagram, {CHANNELS[c]} (plane {plane})')
            fig_c.colorbar(mesh, ax=ax, label=f'dB re 1 {unit}')
        for fig, name in ((fig_w, f'waterfall_{g}.png'), (fig_c, f'campbell_{g}.png')):
            fig.tight_layout()
            fig.savefig(out / name, dpi=110)
            plt.close(fig)
            files.append(out / name)
    return files


def report_markdown(texts: Sequence[str], plot_files: Sequence[Path], report: Path) -> str:
    """One shareable markdown file: the tables, then the plots linked relative to the report."""
    lines = ['# AMB run analysis', '']
    lines += list(texts)
    if plot_files:
        lines += ['## Plots', '']
        for p in plot_files:
            rel = Path(p).resolve().relative_to(report.resolve().parent) if Path(p).resolve().is_relative_to(
                report.resolve().parent) else Path(p).resolve()
            lines += [f'![{Path(p).stem}]({rel.as_posix()})', '']
    return '\n'.join(lines)


def _public_fields(res: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in res.items() if not k.startswith('_')}


@cli.command('analyze', bag_io.BagError, argparse.ArgumentTypeError)
def main(argv: Sequence[str] | None = None) -> int:
    ap = cli.ArgumentParser(prog='analyze', description=__doc__.split('\n')[0])
    ap.add_argument('bag')
    ap.add_argument('--window', type=window_argument, default=None,
                    help="t0:t1 in sim seconds (step / control rate), or 'all' for the whole bag; "
                         'default: the steady part of the run')
    grp = ap.add_mutually_exclusive_group()
    grp.add_argument('--compare', metavar='BAG2', help='after-bag (analysed with --window too)')
    grp.add_argument('--compare-window', type=parse_window, metavar='T0:T1',
                     help='after-window of the same bag')
    ap.add_argument('--harmonics', default='1,3,5,7', help='orders, e.g. 1,3,5,7')
    ap.add_argument('--resistance', type=cli.positive_float, default=1.0, help='coil resistance for the loss proxy [Ω]')
    ap.add_argument('--control-rate', type=cli.positive_float, default=None, help='override the control rate [Hz]')
    ap.add_argument('--json', metavar='OUT', help='write results as JSON')
    ap.add_argument('--plots', metavar='DIR', help='write PNG plots into DIR')
    ap.add_argument('--waterfall', action='store_true',
                    help='with --plots: waterfall and Campbell views even if the speed is steady in the window')
    ap.add_argument('--profile', help='profile for the clearance circle and model modes '
                                      '(default: the one of <bag>.run/plant_node.params.yaml)')
    ap.add_argument('--report', metavar='MD', help='write tables and plot links into one markdown file '
                                                   '(plots go next to it unless --plots is given)')
    a = ap.parse_args(argv)
    try:
        orders = tuple(int(x) for x in a.harmonics.split(',') if x.strip())
        if not orders or min(orders) < 1:
            raise ValueError
    except ValueError:
        ap.error(f'argument --harmonics: expected positive integers like 1,3,5, got {a.harmonics!r}')
    plot_dir = a.plots or (str(Path(a.report).parent / (Path(a.report).stem + '_plots')) if a.report else None)
    keep = plot_dir is not None
    t_start = time.monotonic()
    profile = profile_for_bag(a.bag, a.profile) if keep else None
    data = load(a.bag)
    if a.window is None:
        window, kind = default_window(data, a.control_rate)
    else:
        window = parse_window(a.window)
        kind = 'whole bag' if window is None else 'requested'
    before = analyze_bag(a.bag, window, orders, a.resistance, a.control_rate, keep, data=data)
    before['window_kind'] = kind
    after = None
    if a.compare:
        after = analyze_bag(a.compare, window, orders, a.resistance, a.control_rate, keep)
    elif a.compare_window:
        after = analyze_bag(a.bag, a.compare_window, orders, a.resistance, a.control_rate, keep,
                            data=data)
    texts = [markdown(before)]
    out: dict[str, Any] = {'result': _public_fields(before)}
    if after is not None:
        cmp = compare(before, after)
        texts += [markdown(after), markdown_compare(cmp, orders)]
        out['after'] = _public_fields(after)
        out['compare'] = cmp
    print('\n'.join(texts))
    n_msgs = sum(len(v) for v in data.values())
    out['analysis_s'] = time.monotonic() - t_start
    print(f'analysed {n_msgs} messages in {out["analysis_s"]:.2f} s', file=sys.stderr)
    if a.json:
        cli.write_json(a.json, out)
    plot_files: list[Path] = []
    if plot_dir:
        res = [before] + ([after] if after is not None else [])
        labels = ['before', 'after'] if after is not None else ['']
        full = analyze_data(data, None, orders, a.resistance, a.control_rate, True, str(a.bag))
        events = transient_events(data, full['control_rate_hz'])
        plot_files = plots(res, labels, plot_dir, full=full, profile=profile,
                           waterfall=True if a.waterfall else None, events=events)
        for p in plot_files:
            print(f'wrote {p}', file=sys.stderr)
    if a.report:
        Path(a.report).parent.mkdir(parents=True, exist_ok=True)
        Path(a.report).write_text(report_markdown(texts, plot_files, Path(a.report)) + '\n')
        print(f'wrote {a.report}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
