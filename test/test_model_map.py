"""The model map (evaluation/model_map.py): its picture, its numbers, and the learner node's topic."""
import zlib
from pathlib import Path

import numpy as np
import pytest

from blimp_learning.evaluation import model_map as mm
from blimp_learning.gp import DynamicsModel, LinearMean

LO, HI = np.array([-1.0, -0.6, -1.0]), np.array([1.0, 0.6, 1.0])


def read_png(data: bytes) -> np.ndarray:
    """An 8-bit RGB, filter-0 PNG (what png_bytes writes) read back with zlib alone."""
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    chunks, k = {}, 8
    while k < len(data):
        n = int.from_bytes(data[k:k + 4], 'big')
        kind, body = data[k + 4:k + 8], data[k + 8:k + 8 + n]
        assert zlib.crc32(kind + body) == int.from_bytes(data[k + 8 + n:k + 12 + n], 'big')
        chunks[kind] = chunks.get(kind, b'') + body
        k += 12 + n
    cols, rows = int.from_bytes(chunks[b'IHDR'][:4], 'big'), int.from_bytes(chunks[b'IHDR'][4:8], 'big')
    assert chunks[b'IHDR'][8:] == bytes([8, 2, 0, 0, 0])
    lines = np.frombuffer(zlib.decompress(chunks[b'IDAT']), np.uint8).reshape(rows, 1 + 3 * cols)
    assert np.all(lines[:, 0] == 0)
    return lines[:, 1:].reshape(rows, cols, 3)


def test_the_colour_map_reads_back_and_the_image_has_the_documented_layout():
    assert mm.VIRIDIS.shape == (256, 3) and mm.VIRIDIS.dtype == np.uint8
    # every value of a lattice comes back from its colour (within two steps of the map: neighbouring
    # entries can round to the same rgb8 colour)
    img = mm.draw(np.full((mm.GRID, mm.GRID), 0.37), LO, HI, size=64)
    assert img.shape == mm.image_shape(64) == (64, 64 + mm.BAR, 3) and img.dtype == np.uint8
    np.testing.assert_allclose(mm.values_of(img), 0.37, atol=2 / 255)
    # rows are h from the top of the box down, columns ḣ from its lowest up
    ramp = np.outer(np.linspace(0, 1, 8), np.ones(8))          # 0 at the top row (h = hi)
    back = mm.values_of(mm.draw(ramp, LO, HI, size=64))
    assert back[0].mean() < 0.05 and back[-1].mean() > 0.95 and np.all(np.diff(back[:, 10]) >= 0)
    back = mm.values_of(mm.draw(ramp.T, LO, HI, size=64))
    assert back[:, 0].mean() < 0.05 and back[:, -1].mean() > 0.95
    # the colour bar: 1 at the top, 0 at the bottom, after a gap of the background colour
    bar = img[:, 64 + mm.GAP:]
    np.testing.assert_array_equal(bar[0, 0], mm.VIRIDIS[255])
    np.testing.assert_array_equal(bar[-1, 0], mm.VIRIDIS[0])
    np.testing.assert_array_equal(img[5, 64], mm.BACKGROUND)
    np.testing.assert_array_equal(mm.colour(np.nan), mm.VIRIDIS[255])   # no number: nothing known


def test_markers_sit_where_their_states_are_and_points_outside_the_box_are_left_out():
    size = 100
    points = np.array([[1.0, -0.6], [0.0, 0.0], [3.0, 0.0]])   # top-left corner, centre, above the box
    img = mm.draw(np.full((4, 4), 0.2), LO, HI, size, points=points, target=[-0.5, 0.3])
    white = np.all(img[:, :size] == mm.POINT_COLOUR, axis=2)
    red = np.all(img[:, :size] == mm.TARGET_COLOUR, axis=2)
    row, col = mm.pixel_of(LO, HI, size, [1.0, 0.0], [-0.6, 0.0])
    assert white[0, 0] and white[int(round(row[1])), int(round(col[1]))]
    assert white.sum() == 5 + 3     # a full dot at the centre, a quarter of one in the corner
    row, col = mm.pixel_of(LO, HI, size, -0.5, 0.3)
    assert red[int(round(row)), int(round(col))]                    # the cross's centre
    rows, cols = np.nonzero(red)
    assert abs(rows.mean() - row) < 1 and abs(cols.mean() - col) < 1
    assert np.isnan(mm.values_of(img)[white | red]).all()          # markers are not values


def test_the_viable_set_hatches_only_the_cells_outside_it():
    viable = np.ones((6, 6), bool)
    viable[:3] = False                                     # the upper half of the box is not viable
    plain = mm.draw(np.full((4, 4), 0.8), LO, HI, 60)
    hatched = mm.draw(np.full((4, 4), 0.8), LO, HI, 60, viable=viable)
    changed = np.any(plain != hatched, axis=2)
    assert not changed[30:].any()
    assert 0.4 < changed[:30].mean() < 0.6                 # every other diagonal pair of pixels
    assert np.all(hatched[:30][changed[:30]] < plain[:30][changed[:30]])


def test_png_bytes_round_trip():
    rgb = np.random.default_rng(0).integers(0, 256, (7, 11, 3), dtype=np.uint8)
    np.testing.assert_array_equal(read_png(mm.png_bytes(rgb)), rgb)


def fitted_model():
    """A model fitted on transitions in the lower-left quarter of the (h, ḣ) box only."""
    rng = np.random.default_rng(1)
    S = np.column_stack([rng.uniform(-1, 0, 80), rng.uniform(-0.6, 0, 80)])
    A = rng.uniform(-0.2, 0.2, (80, 1))
    S1 = S + 0.25 * np.column_stack([S[:, 1], 0.1 * A[:, 0] - 0.05 * np.sin(3 * S[:, 0])])
    return DynamicsModel(2, 1, output='delta', restarts=0, seed=0, noise_floor=0.005).fit(S, A, S1)


def test_the_relative_std_is_the_gps_own_and_falls_where_the_data_are():
    model = fitted_model()
    values, prior = mm.relative_std(model.gp, lambda X: X, LO, HI, [0.0])
    X = np.hstack([mm.grid_states(LO, HI), np.zeros((mm.GRID ** 2, 1))])
    np.testing.assert_allclose(values.ravel(), np.sqrt(model.gp.predict(X)[1][:, 1]) / prior, rtol=1e-12)
    far = model.gp.predict(np.array([[50.0, 50.0, 0.0]]))[1][0, 1]
    assert np.sqrt(far) > model.gp.params['noise'][1]
    assert prior == pytest.approx(np.sqrt(far), rel=1e-6)     # the prior: far from all data
    n = mm.GRID // 2
    assert values[n:, :n].mean() < 0.5 * values[:n, n:].mean()     # flown (low h, low ḣ) vs not


def test_a_residual_fitted_below_the_noise_maps_as_known_not_as_the_prior():
    # ḣ' = nominal + a constant + noise: the standardisation's mean holds the constant, the fitted
    # amplitude collapses, and std ÷ prior would read 1 (nothing learned) over the whole box.
    rng = np.random.default_rng(2)
    S = np.column_stack([rng.uniform(-1, 1, 120), rng.uniform(-0.6, 0.6, 120)])
    A = rng.uniform(-1, 1, (120, 1))
    A0, B0 = np.array([[1.0, 0.25], [0.0, 1.0]]), np.array([[0.0049], [0.04]])
    S1 = S @ A0.T + A @ B0.T + [0.0, 0.01] + rng.normal(0, 0.02, (120, 2))
    model = DynamicsModel(2, 1, output='next', mean=LinearMean(A0, B0), restarts=2, seed=0, noise_floor=0.01,
                          length_floor=0.3 * (HI - LO)).fit(S, A, S1)   # the learner's floors
    p = model.gp.params
    assert np.hypot(p['v'][1], p['w'][1]) < 0.1 * p['noise'][1]       # the collapse
    values, scale = mm.relative_std(model.gp, lambda X: X, LO, HI, [0.0])
    assert scale == p['noise'][1]
    assert values.max() < 0.1


def test_an_unfitted_learner_maps_the_prior_and_a_fitted_one_its_model():
    from blimp_learning.online.config import LearnerConfig
    from blimp_learning.online.learner import OnlineLearner
    learner = OnlineLearner(LearnerConfig())
    everywhere = np.ones((8, 8), dtype=bool)   # no hatching: the colours read back as values
    img, prior = mm.model_map(learner, size=32, viable=everywhere)
    assert np.isnan(prior) and np.all(mm.values_of(img) == 1.0)
    learner.model, learner.fitted = fitted_model(), True
    img, prior = mm.model_map(learner, [0.0], [0.5, 0.2], size=32)
    expected = mm.draw(mm.relative_std(learner.model.gp, learner.model_inputs, LO, HI, [0.0])[0],
                       LO, HI, 32, target=[0.5, 0.2], viable=mm.viable_grid(learner, [0.0]))
    np.testing.assert_array_equal(img, expected)
    grid = mm.viable_grid(learner, [0.0])   # fast toward a wall next to it: never viable
    assert not grid[0, -1] and not grid[-1, 0]


def test_the_viable_lattice_is_drawn_again_at_a_new_action_or_after_a_few_maps():
    from blimp_learning.online.config import LearnerConfig
    from blimp_learning.online.learner import OnlineLearner
    learner = OnlineLearner(LearnerConfig())
    learner.model, learner.fitted = fitted_model(), True
    lattice = mm.ViableLattice()
    first = lattice(learner, [0.9])
    np.testing.assert_array_equal(first, mm.viable_grid(learner, [0.9]))
    assert all(lattice(learner, [0.9]) is first for _ in range(mm.VIABLE_EVERY - 1))
    again = lattice(learner, [0.9])                       # due: the model may have moved
    assert again is not first
    other = lattice(learner, [-0.9])                      # a new a*: at once
    assert other is not again
    np.testing.assert_array_equal(other, mm.viable_grid(learner, [-0.9]))


def test_the_learner_node_publishes_its_model_map_after_each_cycle(graph, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Image
    from test_learner_node import saved_state

    from blimp_learning.bag.decode import decode_model_maps
    from blimp_learning.ros.learner_node import LearnerNode
    path, _ = saved_state(tmp_path)
    learner = graph.add(LearnerNode(context=graph.context, parameter_overrides=[
        Parameter('load_path', value=str(path)), Parameter('inline_cycle', value=True),
        Parameter('retrain_period', value=0.1), Parameter('noise_floor', value=0.01),
        Parameter('n_candidates', value=300), Parameter('model_map_size', value=48)]))
    probe = graph.add(Node('probe', context=graph.context))
    images, statuses = [], []
    probe.create_subscription(Image, '/blimp/learner/model_map', images.append, 10)
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda m: statuses.extend(
        s for s in m.status if s.name == 'blimp_learning/learner'), 10)
    assert graph.spin_until(lambda: len(images) >= 2 and statuses, 20)
    msg = images[-1]
    assert (msg.height, msg.width, msg.encoding, msg.step) == (48, 48 + mm.BAR, 'rgb8', 3 * (48 + mm.BAR))
    from rclpy.serialization import serialize_message
    _, (rgb,), bad = decode_model_maps(np.zeros(1), [serialize_message(msg)])   # as a bag reads it
    pub = learner.last_publication
    # The viable lattice hatched is the node's ViableLattice's, of this or a recent cycle.
    assert learner.viable.shape == (mm.VIABLE_GRID, mm.VIABLE_GRID) and learner.viable.dtype == bool
    expected, prior = mm.model_map(learner.learner, pub.a_star, pub.s_star, 48, learner.viable)
    np.testing.assert_array_equal(rgb, expected)
    values = {kv.key: kv.value for kv in statuses[-1].values}
    assert float(values['model_map_prior_std']) == pytest.approx(prior) and prior > 0
    assert 'held_out_vs_nominal' in values
    learner.set_parameters([Parameter('model_map', value=False)])    # off at run time
    graph.spin_until(lambda: False, 0.3)
    n = len(images)
    cycles = learner.cycles
    assert graph.spin_until(lambda: learner.cycles >= cycles + 3, 10)
    graph.spin_until(lambda: False, 0.2)
    assert len(images) == n


def assert_the_demo_bag_maps_the_uncertainty_falling_where_it_flew(bag_dir, size: int) -> None:
    """A `blimp demo` bag (test_closed_loop's): a model map per cycle, as rosbags decodes it, whose
    ḣ std over the cells flown before the last frame drops from the first frame (the prior) to the
    last, and ends below the std over the cells not flown.

    (From a fitted frame to a later one the map need not fall: each refit moves the scale.)
    """
    from rosbags.highlevel import AnyReader

    from blimp_learning.bag.reader import open_bag, read_run
    from blimp_learning.bag.writer import TYPESTORE
    from blimp_learning.contract import MODEL_MAP
    frames, times = [], []
    with AnyReader([Path(bag_dir)], default_typestore=TYPESTORE) as reader:
        for conn, t, raw in reader.messages([c for c in reader.connections if c.topic == MODEL_MAP]):
            msg = reader.deserialize(raw, conn.msgtype)
            cols = size + mm.BAR
            assert (msg.height, msg.width, msg.encoding, msg.step) == (size, cols, 'rgb8', 3 * cols)
            frames.append(np.asarray(msg.data, np.uint8).reshape(mm.image_shape(size)))
            times.append(t * 1e-9)
    run = read_run(open_bag(bag_dir))
    assert len(frames) >= 0.9 * run.states.t[-1] / 2.5         # one per retrain period
    flown = run.states.s[run.states.t <= times[-1]]
    row, col = (np.rint(p).astype(int) for p in mm.pixel_of(LO, HI, size, flown[:, 0], flown[:, 1]))
    inside = (row >= 0) & (row < size) & (col >= 0) & (col < size)
    visited = np.zeros((size, size), bool)
    visited[row[inside], col[inside]] = True
    values = [mm.values_of(f) for f in frames]
    assert np.nanmin(values[0]) == 1.0                             # the first: the prior everywhere
    last = np.nanmean(values[-1][visited])
    assert last < 0.8 * np.nanmean(values[0][visited]), last
    unflown = np.nanmean(values[-1][~visited])
    assert last < unflown, (last, unflown)   # never certain where it has not flown (amplitude_floor)
