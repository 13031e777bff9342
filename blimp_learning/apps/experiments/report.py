"""The markdown summary of an experiment: final errors, paired tests, points to a reference error."""
from collections import defaultdict
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from scipy import stats


def curves(rows: List[dict], key: str) -> Dict[str, Dict[int, Dict[int, float]]]:
    """{method: {n_points: {seed: value of column key}}}."""
    out = defaultdict(lambda: defaultdict(dict))
    for r in rows:
        out[r['method']][int(r['n_points'])][int(r['seed'])] = float(r[key])
    return out


def mean_curve(c: Dict[int, Dict[int, float]]) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n (k,), mean (k,), std (k,)) over seeds of one method's curve."""
    ns = np.array(sorted(c))
    vals = [np.array(list(c[n].values())) for n in ns]
    return ns, np.array([v.mean() for v in vals]), np.array([v.std() for v in vals])


def points_to_reach(c: Dict[int, Dict[int, float]], level: float, stat=np.mean) -> Optional[int]:
    """Fewest training points at which stat (mean) over seeds is at or below level (None: never)."""
    ns = np.array(sorted(c))
    curve = np.array([stat(list(c[n].values())) for n in ns])
    hit = np.flatnonzero(curve <= level)
    return int(ns[hit[0]]) if hit.size else None


def paired(a: Dict[int, float], b: Dict[int, float]) -> Tuple[float, float, float, int, int]:
    """(median ratio a/b, Wilcoxon signed-rank p, paired t-test p on log RMSE, seeds where a < b, seeds).

    Both tests two-sided, over the seeds present in both; NaN p with fewer than 2 seeds.
    """
    seeds = sorted(set(a) & set(b))
    x, y = np.array([a[s] for s in seeds]), np.array([b[s] for s in seeds])
    p_w = p_t = float('nan')
    if len(seeds) >= 2:
        try:
            p_w = float(stats.wilcoxon(x, y).pvalue)
        except ValueError:      # every difference zero
            p_w = float('nan')
        d = np.log(x) - np.log(y)
        p_t = float(stats.ttest_1samp(d, 0.0).pvalue) if np.std(d) > 0 else float('nan')
    ratio = float(np.median(x / y)) if seeds else float('nan')
    return ratio, p_w, p_t, int(np.sum(x < y)), len(seeds)


def verdict(ratio: float, p: float, alpha: float = 0.05) -> str:
    """'lower', 'higher' (significant at alpha, by the median ratio's side) or 'no significant difference'."""
    if not np.isfinite(p) or p >= alpha:
        return 'no significant difference'
    return 'lower' if ratio < 1 else 'higher'


def _fmt(v: Optional[float], digits: int = 3) -> str:
    return '—' if v is None else f'{v:.{digits}g}'


def _mean_at(c: Dict[int, Dict[int, float]], n: int) -> float:
    return float(np.mean(list(c[n].values())))


def summary(rows: List[dict], tests: Sequence[str], outputs: Sequence[str], units: Sequence[str],
            methods: Sequence, pairs: Sequence[Tuple[str, str]], reference: Dict[str, str],
            header: str = '', default_group: Sequence[str] = ()) -> Tuple[str, Optional[str]]:
    """The markdown summary and the method of ``default_group`` needing the fewest points.

    reference: {method: the method whose mean error at the final budget (last test set) it must
    reach}. Points to reach are judged on the last (largest) test set; the fewest points take
    the worst output (every output must reach its reference), ties broken by the same count
    with medians, then by the final error relative to the reference.
    The first pair is the headline claim; its verdict per output is spelled out.
    """
    present = {r['method'] for r in rows}
    names = [m.name for m in methods if m.name in present]
    labels = {m.name: (m.label or m.name) for m in methods}
    big = tests[-1]
    cv = {(t, o): curves(rows, f'rmse_{t}_{o}') for t in tests for o in outputs}
    n_final = min(max(cv[(big, outputs[0])][m]) for m in names)
    seeds = sorted({int(r['seed']) for r in rows})
    in_units = ', '.join(f'{o} [{u}]' for o, u in zip(outputs, units, strict=True))
    lines = [header, '',
             f'Seeds: {len(seeds)} ({seeds[0]}–{seeds[-1]}). Final budget: {n_final} training points. '
             f'RMSE against the noise-free next state, in {in_units}.', '',
             f'## RMSE at {n_final} points (mean ± std over seeds)', '']
    head = '| method | ' + ' | '.join(f'{o} ({t})' for t in tests for o in outputs) + ' |'
    lines += [head, '|' + '---|' * (1 + len(tests) * len(outputs))]
    for m in names:
        cells = []
        for t in tests:
            for o in outputs:
                v = np.array(list(cv[(t, o)][m].get(n_final, {}).values()))
                cells.append(f'{v.mean():.3g} ± {v.std():.2g}' if v.size else '—')
        lines.append(f'| {labels[m]} | ' + ' | '.join(cells) + ' |')
    lines += ['', f'## Paired comparisons at {n_final} points', '',
              'ratio = median over seeds of RMSE(first) / RMSE(second); p = two-sided Wilcoxon signed-rank '
              '(p_t: paired t-test on log RMSE); wins = seeds where the first is lower. '
              f'With {len(seeds)} seeds the smallest possible Wilcoxon p is '
              f'{2 * 0.5 ** len(seeds):.2g}.', '',
              '| comparison | test set | output | ratio | p | p_t | wins |', '|---|---|---|---|---|---|---|']
    verdicts = []
    for a, b in pairs:
        if a not in names or b not in names:
            continue
        for t in tests:
            for o in outputs:
                c = cv[(t, o)]
                ratio, p, p_t, wins, k = paired(c[a].get(n_final, {}), c[b].get(n_final, {}))
                lines.append(f'| {labels[a]} vs {labels[b]} | {t} | {o} | {ratio:.3f} | {_fmt(p, 2)} '
                             f'| {_fmt(p_t, 2)} | {wins}/{k} |')
                if t == big:
                    verdicts.append((a, b, o, ratio, p))
    if verdicts:
        lines += ['', f'Verdicts on the {big} test set (Wilcoxon, α = 0.05), the first method\'s error:', '']
        for a, b, o, ratio, p in verdicts:
            lines.append(f'- {labels[a]} vs {labels[b]}, {o}: **{verdict(ratio, p)}** '
                         f'(ratio {ratio:.2f}, p {_fmt(p, 2)})')
    lines += ['', f'## Points needed to reach the reference error ({big} test set)', '',
              'The reference error is the mean RMSE of the reference method at the final budget; points = '
              'fewest training points (initial ones included) at which the mean over seeds is at or below '
              'it (— : not within the budget). The last column does the same with medians over seeds '
              '(one bad seed moves a mean).', '',
              '| method | reference | ' + ' | '.join(f'{o}' for o in outputs) + ' | all outputs | medians |',
              '|' + '---|' * (4 + len(outputs))]
    best, best_key = None, None
    for m in names:
        ref = reference.get(m)
        if ref is None or ref not in names:
            continue
        need = [points_to_reach(cv[(big, o)][m], _mean_at(cv[(big, o)][ref], n_final)) for o in outputs]
        worst = None if any(v is None for v in need) else max(need)
        med = [points_to_reach(cv[(big, o)][m], float(np.median(list(cv[(big, o)][ref][n_final].values()))),
                               np.median) for o in outputs]
        worst_med = None if any(v is None for v in med) else max(med)
        lines.append(f'| {labels[m]} | {labels[ref]} | ' + ' | '.join(_fmt(v) for v in need)
                     + f' | {_fmt(worst)} | {_fmt(worst_med)} |')
        if m in default_group:
            final = sum(_mean_at(cv[(big, o)][m], n_final) / _mean_at(cv[(big, o)][ref], n_final)
                        for o in outputs)
            never = 10 ** 9
            key = (never if worst is None else worst, never if worst_med is None else worst_med, final)
            if best_key is None or key < best_key:
                best, best_key = m, key
    return '\n'.join(lines) + '\n', best
