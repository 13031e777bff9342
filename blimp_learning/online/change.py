"""Change detection on a model's standardised one-step prediction errors (docs/architecture.md §6).

Each new transition gives, per output i, z_i = (s'_i − μ_i) / σ_i with μ, σ² the model's
predictive mean and variance plus its noise variance. If the dynamics have not changed, z has
mean zero; a sudden change (a lift step) shifts its mean. The test is a two-sided CUSUM (Page
1954) per output on block means of z:

- BLOCK consecutive transitions are averaged. Consecutive errors are not independent: the sensor
  noise of s' is the next transition's input noise, so z has a lag-1 correlation of about −0.43
  (measured in steady flight on both blimps of ``blimp experiment settings``, correlation beyond
  lag 1 under 0.03). Block means of 20 are nearly independent, and their variance (0.15–0.3 of
  an independent sequence's) is what the test must be scaled by.
- Each block mean b is centred and scaled by its own running mean m and variance v (exponential
  averages over SCALE_BLOCKS blocks; plain averages until then): y = (b − m) / √v is about
  N(0, 1) whatever the model's calibration. A model over- or under-confident by a constant
  factor neither raises nor hides alarms, and neither does a lasting small bias: measured in
  steady flight, the GP's h prediction kept a bias of about half a block standard deviation
  (−0.06 in z) for an hour, which without centring alarmed at thresholds up to 10. What the
  test reacts to is a change of the mean of z faster than m follows.
- S⁺ ← max(0, S⁺ + y − k), S⁻ ← max(0, S⁻ − y − k); an alarm when either exceeds the threshold
  h. For independent N(0, 1) block means, Siegmund's approximation gives the mean number of
  blocks to a false alarm of one side, :func:`cusum_arl`.

The test is armed once WARMUP_BLOCKS blocks set the scale, and again HOLDOFF_BLOCKS blocks after
an alarm (the model refitted on what was flown since needs that long to settle). The change is
taken to have started just after the alarming sum last stood at zero (:attr:`ChangeDetector.onset`).
Cost: O(n_outputs) per transition, constant memory.
"""
import math

import numpy as np

BLOCK = 20            # transitions per block mean (5 s at 4 Hz)
REFERENCE = 0.5       # k: half the shift, in block standard deviations, the test is tuned for
SCALE_BLOCKS = 30     # memory of the block means' mean and variance (600 transitions)
# Blocks before the first test: the scale's full memory (600 transitions, ~4 min of flight). Armed
# after 10 blocks, it raised 5 alarms in 20 steady 300 s flights, between 120 and 300 s, while the
# model was still learning fast (blimp experiment settings, both blimps); after 30, none, and the
# same lift steps at 300 s were detected as soon.
WARMUP_BLOCKS = 30
HOLDOFF_BLOCKS = 6    # blocks after an alarm before the next test (30 s at 4 Hz)


def standardised_errors(model, S: np.ndarray, A: np.ndarray, S1: np.ndarray) -> np.ndarray:
    """Z (N, n) of transitions S, A → S1 under ``model``'s GP: the one-step errors in its std devs.

    The GP's own prediction, not the guard's shrunken mean nominal + w·δ: the GP's variance
    describes its error, not that of a mean whose bias (1 − w)·δ varies over the box.
    """
    return (S1 - model.gp_mean(S, A)) / np.sqrt(model.predict(S, A)[1] + model.gp.noise_var)


def cusum_arl(shift: float, threshold: float, reference: float = REFERENCE) -> float:
    """Siegmund's approximation of a one-sided CUSUM's average run length, in samples.

    For independent N(shift, 1) samples and S ← max(0, S + x − reference) alarming above
    ``threshold``: (exp(−2Δb) + 2Δb − 1) / (2Δ²) with Δ = shift − reference and b = threshold +
    1.166; b² at Δ = 0.
    """
    delta, b = shift - reference, threshold + 1.166
    if abs(delta) < 1e-9:
        return b * b
    return (math.exp(-2 * delta * b) + 2 * delta * b - 1) / (2 * delta * delta)


class ChangeDetector:
    """Two-sided CUSUM per output on scaled block means of standardised errors.

    ``threshold`` is h in block standard deviations (> 0). Feed rows of z with :meth:`update`;
    it returns True when a change is detected, after which the sums restart.
    """

    def __init__(self, n_outputs: int, threshold: float, block: int = BLOCK, reference: float = REFERENCE,
                 scale_blocks: int = SCALE_BLOCKS, warmup_blocks: int = WARMUP_BLOCKS,
                 holdoff_blocks: int = HOLDOFF_BLOCKS):
        if not threshold > 0:
            raise ValueError(f'threshold must be positive, got {threshold}')
        if block < 1 or scale_blocks < 1 or warmup_blocks < 1 or holdoff_blocks < 0:
            raise ValueError('block, scale_blocks and warmup_blocks must be ≥ 1, holdoff_blocks ≥ 0')
        self.n_outputs, self.threshold, self.block, self.reference = n_outputs, threshold, block, reference
        self.scale_blocks, self.holdoff_blocks = scale_blocks, holdoff_blocks
        self.seen = 0                               # transitions fed
        self.skipped = 0                            # rows with a non-finite value, not fed
        self.n_blocks = 0                           # blocks that entered the scale
        self.mean = np.zeros(n_outputs)             # m: running mean of block means
        self.variance = np.zeros(n_outputs)         # v: their running variance about m
        self.upper = np.zeros(n_outputs)            # S⁺
        self.lower = np.zeros(n_outputs)            # S⁻
        self.upper_zero = np.zeros(n_outputs, int)  # transitions seen when S⁺ last stood at 0
        self.lower_zero = np.zeros(n_outputs, int)
        self.armed_at = warmup_blocks               # first block (count) that is tested
        self.onset = 0                              # of the last alarm: transitions seen at its start
        self._sum = np.zeros(n_outputs)
        self._count = 0

    @property
    def statistic(self) -> float:
        """The larger CUSUM sum over outputs and sides, in block standard deviations."""
        return float(max(self.upper.max(), self.lower.max()))

    def update(self, Z) -> bool:
        """Feed z rows (N, n_outputs); True if a change was detected (the sums then restart).

        A row with a non-finite value is skipped and counted in ``skipped``.
        """
        alarm = False
        for z in np.atleast_2d(np.asarray(Z, dtype=float)):
            if z.shape != (self.n_outputs,):
                raise ValueError(f'z rows must have {self.n_outputs} values, got {z.shape}')
            if not np.all(np.isfinite(z)):
                self.skipped += 1
                continue
            self.seen += 1
            self._sum += z
            self._count += 1
            if self._count == self.block:
                alarm = self._end_block(self._sum / self.block) or alarm
                self._sum[:], self._count = 0.0, 0
        return alarm

    def _end_block(self, b: np.ndarray) -> bool:
        alarm = False
        if self.n_blocks >= self.armed_at:
            y = (b - self.mean) / np.sqrt(self.variance)
            self.upper = np.maximum(0.0, self.upper + y - self.reference)
            self.lower = np.maximum(0.0, self.lower - y - self.reference)
            self.upper_zero[self.upper == 0] = self.seen
            self.lower_zero[self.lower == 0] = self.seen
            over = np.concatenate([self.upper, self.lower]) > self.threshold
            if over.any():
                zero = np.concatenate([self.upper_zero, self.lower_zero])
                self.onset = int(np.min(zero[over]))
                self.restart()
                alarm = True
        else:
            self.upper_zero[:] = self.lower_zero[:] = self.seen
        self.n_blocks += 1
        weight = 1.0 / min(self.n_blocks, self.scale_blocks)
        step = b - self.mean
        self.mean += weight * step
        self.variance += weight * ((1 - weight) * step * step - self.variance)
        return alarm

    def restart(self) -> None:
        """Zero the sums and wait HOLDOFF_BLOCKS blocks before the next test; the scale stays."""
        self.upper[:] = self.lower[:] = 0.0
        self.upper_zero[:] = self.lower_zero[:] = self.seen
        self.armed_at = max(self.armed_at, self.n_blocks + 1 + self.holdoff_blocks)

    def state(self) -> dict:
        """Arrays to save: what :meth:`load_state` needs to resume the test where it was."""
        return {'seen': np.array(self.seen), 'n_blocks': np.array(self.n_blocks),
                'mean': self.mean.copy(), 'variance': self.variance.copy(), 'upper': self.upper.copy(),
                'lower': self.lower.copy(), 'upper_zero': self.upper_zero.copy(),
                'lower_zero': self.lower_zero.copy(), 'armed_at': np.array(self.armed_at),
                'onset': np.array(self.onset), 'sum': self._sum.copy(), 'count': np.array(self._count)}

    def load_state(self, state: dict) -> None:
        """Resume from :meth:`state`'s arrays; ValueError if they are for other outputs."""
        missing = set(self.state()) - set(state)
        if missing:
            raise ValueError(f'change detector state without {", ".join(sorted(missing))}')
        if np.shape(state['mean']) != (self.n_outputs,):
            raise ValueError(f'change detector state for {np.size(state["mean"])} outputs, '
                             f'expected {self.n_outputs}')
        self.seen, self.n_blocks = int(state['seen']), int(state['n_blocks'])
        self.armed_at, self.onset = int(state['armed_at']), int(state['onset'])
        self._count = int(state['count'])
        for name in ('mean', 'variance', 'upper', 'lower', 'upper_zero', 'lower_zero'):
            setattr(self, name, np.array(state[name], dtype=getattr(self, name).dtype))
        self._sum = np.array(state['sum'], dtype=float)
