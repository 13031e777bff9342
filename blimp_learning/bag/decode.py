"""Vectorised CDR decoding of the contract topics into the arrays of ``bag.recorded`` (no ROS package).

Messages of one topic almost always share their byte layout (same frame ids, same
MultiArray layout), so they are decoded as one 2-D byte block with fixed field offsets.
The layout is computed from the CDR rules for the first message of each group and checked
for every row; anything irregular goes through rosbags' deserializer instead. A message is
kept or rejected by the same ``contract`` checks the nodes apply to it live.

Each ``decode_*`` takes one topic's bag timestamps [ns] and CDR bytes (``Bag.raw``) and returns
the decoded arrays and the number of messages rejected.
"""
import struct
from collections import defaultdict
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from blimp_learning import contract
from blimp_learning.bag.recorded import Commands, Diagnostics, Jacobians, States, Targets
from blimp_learning.bag.writer import TYPESTORE
from blimp_learning.contract import (
    CLOCK,
    COMMAND,
    CONTRACT,
    DIAGNOSTICS,
    JACOBIAN_ENDS_OFFSET,
    JACOBIAN_OFFSET,
    JACOBIANS,
    MODEL_MAP,
    MODEL_MAP_ENCODING,
    STATE,
    TARGET,
    TARGET_OFFSET,
    cdr_align,
)

_CDR_LE = b'\x00\x01'


def deserialize(data: bytes, msgtype: str):
    """The rosbags message, or None if the bytes are not a valid CDR ``msgtype``."""
    try:
        return TYPESTORE.deserialize_cdr(data, msgtype)
    except Exception:  # noqa: BLE001 -- rosbags raises SerdeError, struct.error, IndexError...
        return None


def _groups(raw: List[bytes]) -> Dict[int, List[int]]:
    """Indices of messages grouped by byte length (equal layouts have equal lengths)."""
    groups: Dict[int, List[int]] = defaultdict(list)
    for k, data in enumerate(raw):
        groups[len(data)].append(k)
    return groups


def _block(raw: List[bytes], idx: np.ndarray, length: int) -> np.ndarray:
    return np.frombuffer(b''.join(raw[k] for k in idx), dtype=np.uint8).reshape(len(idx), length)


def _f64(block: np.ndarray, offset: int, count: int = 1) -> np.ndarray:
    return np.ascontiguousarray(block[:, offset:offset + 8 * count]).view('<f8')


def _u32(block: np.ndarray, offset: int, dtype: str = '<u4') -> np.ndarray:
    return np.ascontiguousarray(block[:, offset:offset + 4]).view(dtype)[:, 0]


def _same_prefix(block: np.ndarray, end: int) -> np.ndarray:
    """Rows whose first ``end`` bytes (past the stamp) equal the first row's: same layout."""
    return np.all(block[:, 12:end] == block[0, 12:end], axis=1)


# --- /blimp/state ------------------------------------------------------------------------------

def state_of(msg) -> Tuple[float, np.ndarray]:
    """(t, s) of one decoded state message; NaN if it is undecodable (None) or not finite."""
    if msg is not None:
        try:
            return contract.state_of(msg)
        except ValueError:
            pass
    return np.nan, np.full(2, np.nan)


def decode_states(t_ns: np.ndarray, raw: List[bytes]) -> Tuple[States, int]:
    """/blimp/state; a state is rejected if undecodable or not finite (``contract.state_values``)."""
    n = len(raw)
    stamp, h, hdot = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    for length, idx in _groups(raw).items():
        idx = np.asarray(idx)
        first = raw[idx[0]]
        offsets = None
        if first[:2] == _CDR_LE and length >= 24 and deserialize(first, CONTRACT[STATE].msgtype) is not None:
            offsets = contract.odometry_offsets(first)
        if offsets is not None:
            strings_end, z_off, w_off = offsets
            if w_off + 8 <= length:
                block = _block(raw, idx, length)
                same = _same_prefix(block, strings_end)
                sub, rows = block[same], idx[same]
                stamp[rows] = _u32(sub, 4, '<i4') + _u32(sub, 8) * 1e-9
                h[rows] = _f64(sub, z_off)[:, 0]
                hdot[rows] = _f64(sub, w_off)[:, 0]
                idx = idx[~same]
        for k in idx:  # irregular layouts: the general deserializer
            stamp[k], (h[k], hdot[k]) = state_of(deserialize(raw[k], CONTRACT[STATE].msgtype))
    ok = np.isfinite(h) & np.isfinite(hdot)
    return States(t_ns[ok] * 1e-9, stamp[ok], h[ok], hdot[ok]), int(n - ok.sum())


# --- Float64MultiArray topics ------------------------------------------------------------------

def _data_offset(data: bytes) -> int:
    """Absolute offset of the first element of ``data`` in a CDR Float64MultiArray."""
    (ndim,) = struct.unpack_from('<I', data, 4)
    p = 4
    for _ in range(ndim):
        (n,) = struct.unpack_from('<I', data, 4 + p)      # label
        p = cdr_align(p + 4 + n, 4) + 8                   # size, stride
    p += 4                                                # layout.data_offset
    return 4 + cdr_align(p + 4, 8)                        # sequence length, then 8-aligned doubles


#: ``start(dims, offset, size)``: the index of the first value kept; ValueError if the layout
#: breaks the contract.
LayoutCheck = Callable[[tuple, int, int], int]


def _start(check: LayoutCheck, msg) -> int:
    """``check`` on a decoded message's layout; -1 if it is undecodable or refused."""
    if msg is None:
        return -1
    try:
        return check(contract.dims_of(msg.layout), msg.layout.data_offset, len(msg.data))
    except (ValueError, IndexError):
        return -1


def _multiarrays(raw: List[bytes], msgtype: str, check: LayoutCheck) -> Tuple[np.ndarray, np.ndarray, int]:
    """(rows kept (K,), values (K, L), rejected) of Float64MultiArray messages.

    A message is kept if ``check`` accepts its layout and the number of values from its start
    equals the first kept one's; the values are read as one block per group of identical layouts.
    """
    kept: List[np.ndarray] = []
    values: List[np.ndarray] = []
    width = None
    bad = 0
    for length, idx in _groups(raw).items():
        idx = np.asarray(idx)
        first = raw[idx[0]]
        msg = deserialize(first, msgtype)
        start = _start(check, msg)
        if start >= 0 and first[:2] == _CDR_LE and (width is None or len(msg.data) - start == width):
            offset = _data_offset(first)
            if offset + 8 * len(msg.data) <= length:
                width = len(msg.data) - start
                block = _block(raw, idx, length)
                same = _same_prefix(block, offset)
                kept.append(idx[same])
                values.append(_f64(block[same], offset + 8 * start, width))
                idx = idx[~same]
        for k in idx:
            m = deserialize(raw[k], msgtype)
            start = _start(check, m)
            if start >= 0 and (width is None or len(m.data) - start == width):
                width = len(m.data) - start
                kept.append(np.array([k]))
                values.append(np.asarray(m.data, float)[start:].reshape(1, -1))
            else:
                bad += 1
    if not kept:
        return np.zeros(0, int), np.zeros((0, width or 0)), bad
    rows = np.concatenate(kept)
    order = np.argsort(rows, kind='stable')
    return rows[order], np.concatenate(values)[order], bad


def _command_start(dims, offset: int, size: int) -> int:
    n_actions = size - offset
    if n_actions < 1:
        raise ValueError('motor command: no values')
    contract.check_command_layout(dims, offset, size, n_actions)
    return offset     # the command is data[offset:], as the sim and the learner read it


def _target_start(dims, offset: int, size: int) -> int:
    n_actions = size - TARGET_OFFSET - 2
    if n_actions < 1:
        raise ValueError('target: too short')
    contract.check_target_layout(dims, offset, size, 2, n_actions)
    return 0          # keep the stamp and model_seq


def _jacobians_start(dims, offset: int, size: int) -> int:
    if len(dims) != 2:
        raise ValueError('jacobians: layout must have rows and cols')
    n, n_actions = dims[0][1], dims[1][1] - dims[0][1] - contract.jacobian_trailing_columns(offset)
    if n_actions < 1:
        raise ValueError('jacobians: too few columns')
    contract.check_jacobians_layout(dims, offset, size, n, n_actions)
    return 0


def command_of(msg) -> np.ndarray:
    """The values of one decoded command message, NaN if its layout is refused (one value)."""
    start = _start(_command_start, msg)
    return np.asarray(msg.data, float)[start:] if start >= 0 else np.full(1, np.nan)


def decode_commands(t_ns: np.ndarray, raw: List[bytes]) -> Tuple[Commands, int]:
    """/blimp/motor_cmd: the values from data_offset on; rejected if refused or not finite."""
    rows, data, bad = _multiarrays(raw, CONTRACT[COMMAND].msgtype, _command_start)
    ok = np.all(np.isfinite(data), axis=1)
    return Commands(t_ns[rows[ok]] * 1e-9, data[ok]), bad + int((~ok).sum())


def decode_targets(t_ns: np.ndarray, raw: List[bytes]) -> Tuple[Targets, int]:
    """/blimp/learner/target (2 states); rejected as ``contract.target_values`` would."""
    rows, data, bad = _multiarrays(raw, CONTRACT[TARGET].msgtype, _target_start)
    if data.shape[1] == 0:
        data = np.zeros((0, TARGET_OFFSET + 3))
    ok = np.all(np.isfinite(data), axis=1) & contract.valid_stamp_and_seq(data)
    data, rows = data[ok], rows[ok]
    x = data[:, TARGET_OFFSET:]
    return (Targets(t_ns[rows] * 1e-9, data[:, 0] + data[:, 1] * 1e-9, data[:, 2].astype(np.int64),
                    x[:, :2], x[:, 2:]), bad + int((~ok).sum()))


def decode_jacobians(t_ns: np.ndarray, raw: List[bytes]) -> Tuple[Jacobians, int]:
    """/blimp/learner/jacobians; rejected as ``contract.jacobians_values`` would."""
    rows, data, bad = _multiarrays(raw, CONTRACT[JACOBIANS].msgtype, _jacobians_start)
    n, offset = 2, JACOBIAN_OFFSET
    if len(rows):
        layout = deserialize(raw[rows[0]], CONTRACT[JACOBIANS].msgtype).layout
        n, offset = layout.dim[0].size, layout.data_offset
    else:
        data = np.zeros((0, JACOBIAN_OFFSET + n * (n + 2)))
    cols = (data.shape[1] - offset) // n
    ok = np.all(np.isfinite(data), axis=1) & contract.valid_stamp_and_seq(data) & (data[:, 3] > 0)
    data, rows = data[ok], rows[ok]
    M = data[:, offset:].reshape(-1, n, cols)
    ends = offset == JACOBIAN_ENDS_OFFSET
    m = cols - n - contract.jacobian_trailing_columns(offset)
    f_ends = M[:, :, -2:].transpose(0, 2, 1) if ends else np.full((len(M), 2, n), np.nan)
    braking = data[:, contract.JACOBIAN_BRAKING] if ends else np.full((len(M), 2), np.nan)
    return (Jacobians(t_ns[rows] * 1e-9, data[:, 0] + data[:, 1] * 1e-9, data[:, 2].astype(np.int64),
                      data[:, 3], M[:, :, :n], M[:, :, n:n + m], M[:, :, n + m], f_ends, braking),
            bad + int((~ok).sum()))


# --- /diagnostics, /clock and the model map (few messages: rosbags' deserializer) -------------

def decode_diagnostics(t_ns: np.ndarray, raw: List[bytes], hardware_id: Optional[str] = None) -> Diagnostics:
    """/diagnostics, one row per DiagnosticStatus (undecodable messages skipped).

    ``hardware_id``: keep only the statuses of that blimp's nodes (``Diagnostics.left_out``
    counts the others); None keeps all.
    """
    t, names, levels, values = [], [], [], []
    left_out: Dict[str, int] = defaultdict(int)
    for k, data in enumerate(raw):
        msg = deserialize(data, CONTRACT[DIAGNOSTICS].msgtype)
        for status in (msg.status if msg is not None else []):
            if hardware_id is not None and status.hardware_id != hardware_id:
                left_out[status.hardware_id] += 1
                continue
            t.append(t_ns[k] * 1e-9)
            names.append(status.name)
            levels.append(int(status.level))
            values.append({kv.key: kv.value for kv in status.values})
    return Diagnostics(np.asarray(t, float), names, np.asarray(levels, np.int8), values, dict(left_out))


def decode_clock(t_ns: np.ndarray, raw: List[bytes]) -> Tuple[np.ndarray, int]:
    """/clock as (N, 2) rows [bag time, clock value] [s], and the number undecodable."""
    clock = []
    for k, data in enumerate(raw):
        m = deserialize(data, CONTRACT[CLOCK].msgtype)
        if m is not None:
            clock.append((t_ns[k] * 1e-9, m.clock.sec + m.clock.nanosec * 1e-9))
    return np.asarray(clock, float).reshape(-1, 2), len(raw) - len(clock)


def decode_model_maps(t_ns: np.ndarray, raw: List[bytes]) -> Tuple[np.ndarray, List[np.ndarray], int]:
    """The model maps: bag times [s], rgb8 images (rows, cols, 3) uint8, and the number rejected.

    An Image that does not decode, is not rgb8 or whose data does not fill height × step is rejected.
    """
    t, images = [], []
    for k, data in enumerate(raw):
        m = deserialize(data, CONTRACT[MODEL_MAP].msgtype)
        if (m is None or m.encoding != MODEL_MAP_ENCODING or m.step < 3 * m.width
                or len(m.data) != m.height * m.step):
            continue
        rows = np.asarray(m.data, dtype=np.uint8).reshape(m.height, m.step)
        images.append(rows[:, :3 * m.width].reshape(m.height, m.width, 3))
        t.append(t_ns[k] * 1e-9)
    return np.asarray(t, float), images, len(raw) - len(images)
