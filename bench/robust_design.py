"""
A tuning chosen over the model's error range (issue 20, item 3): the frozen-time min zeta.

For each candidate tuning (the correction filter of eq. C2 the estimator uses, the damping
C of eq. D1), the least damped closed-loop mode of the production loop (finite differences,
core/linearization.model_error_modes: the plant on Table 1, the gains, correction, damping
and observer on the model) at the entry (0.54 s) and in the cut (0.8 s), for the exact
model and every group of ``--groups`` at -20 % and +20 %. A tuning's figure is the least
zeta over all of them (below 0: a growing mode somewhere in the range); the robust design
is the candidate with the largest. Exact measurements but for the encoder-alone case,
whose speed is by differences as the loop has it (the quantizer linearised as identity).

Prints a markdown table (a row per candidate: the least zeta, where, and per case), then
the last line ``robust_design_min_zeta: value`` of the chosen candidate. About 10 s of CPU
a case and candidate on this machine.

    .venv/bin/python bench/robust_design.py [--estimator kalman|hgo] [--filters W,..]
                                            [--dampings C1:C2,..] [--hgo-a A,..]
                                            [--groups G,..]
"""

import argparse
from dataclasses import replace
import sys

from robustness import ESTIMATORS

from flexjoint_ros.core import linearization as lin, model_error
from flexjoint_ros.param_files import load_scenario

POINTS = {'entry': 5400, 'cut': 8000}
ERRORS = (-0.2, 0.2)


def candidate_scenario(estimator: str, filter_rad_s: float, damping_nms_per_rad: tuple,
                       hgo_a_rad_s: float = None):
    """Return the paper's pass with ``estimator``, estimated correction, a tuning."""
    method, case = ESTIMATORS[estimator]
    base = load_scenario(overrides={'encoder_case': 'exact' if method == 'hgo' else case})
    if hgo_a_rad_s:
        base = replace(base, observer=replace(base.observer, a=hgo_a_rad_s))
    field = 'force_filter_rad_s' if method == 'hgo' else 'kalman_force_filter_rad_s'
    damping = 'estimated' if any(damping_nms_per_rad) else 'none'
    return replace(base, observer=replace(base.observer, method=method),
                   correction=replace(base.correction, mode='estimated',
                                      **{field: filter_rad_s}),
                   damping=replace(base.damping, mode=damping,
                                   link_damping_nms_per_rad=damping_nms_per_rad)).validate()


def least_zeta(scenario, groups) -> tuple:
    """Return (least zeta, its case and point, {case: least zeta over the points})."""
    cases = [('exact model', {})] + [(f'{g} {100 * e:+.0f} %', {g: e})
                                     for g in groups for e in ERRORS]
    per_case, worst = {}, (float('inf'), '')
    for name, errors in cases:
        try:
            modes = lin.model_error_modes(scenario, errors, POINTS)
        except ArithmeticError as failure:   # an estimate gone non-finite on the way
            per_case[name] = float('-inf')
            worst = min(worst, (float('-inf'), f'{name}: {failure}'))
            continue
        zeta, point = min((m['zeta'], p) for p, m in modes.items())
        per_case[name] = zeta
        worst = min(worst, (zeta, f'{name}, {point}'))
    return worst[0], worst[1], per_case


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--estimator', default='kalman', choices=sorted(ESTIMATORS))
    parser.add_argument('--filters', default='35,20,10',
                        help='eq. C2 bandwidths to try, rad/s, comma separated')
    parser.add_argument('--dampings', default='0:0,30:0.6,150:3',
                        help='C1:C2 of eq. D1 to try, N m s/rad, comma separated')
    parser.add_argument('--hgo-a', default='2000',
                        help="the hgo's pole magnitudes a to try, rad/s, comma separated")
    parser.add_argument('--groups', default='stiffness,rotor_inertia,link_mass',
                        help='model-error groups, comma separated')
    args = parser.parse_args(argv)
    groups = [g for g in args.groups.split(',') if g]
    model_error.validate({g: 0.0 for g in groups})
    filters = [float(w) for w in args.filters.split(',')]
    dampings = [tuple(float(v) for v in c.split(':')) for c in args.dampings.split(',')]
    gains = [float(a) for a in args.hgo_a.split(',')] if args.estimator == 'hgo' else [None]
    rows, best = [], None
    for a in gains:
        for w in filters:
            for c in dampings:
                zeta, where, per_case = least_zeta(candidate_scenario(args.estimator, w, c, a),
                                                   groups)
                rows.append((a, w, c, zeta, where, per_case))
                print(f'  a {a}, filter {w:g} rad/s, C {c}: least zeta {zeta:.3f} ({where})',
                      file=sys.stderr, flush=True)
                if best is None or zeta > best[3]:
                    best = rows[-1]
    names = list(rows[0][5])
    print(f'| {args.estimator}: a rad/s | filter rad/s | C N m s/rad | least zeta | where | '
          + ' | '.join(names) + ' |')
    print('|---|---|---|---|---|' + '---|' * len(names))
    for a, w, c, zeta, where, per_case in rows:
        mark = '**' if (a, w, c) == best[:3] else ''
        print(f"| {a or '-'} | {mark}{w:g}{mark} | {c[0]:g}, {c[1]:g} | {mark}{zeta:.3f}{mark} "
              f'| {where} | ' + ' | '.join(f'{per_case[n]:.3f}' for n in names) + ' |')
    print(f'robust_design_min_zeta: {best[3]:.4f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
