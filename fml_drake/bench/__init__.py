"""The LASA handwriting benchmark: FML and its peers under one protocol.

The harness around the core, kept out of it: nothing in the core imports this package.

Modules
-------
- :mod:`~fml_drake.bench.data`: the 30 shapes of 7 demonstrations, read offline;
- :mod:`~fml_drake.bench.methods`: the FML variants (named :class:`~fml_drake.FmlConfig`
  instances with their grid in mm) and the peers, DMP, ProMP and GMR;
- :mod:`~fml_drake.bench.protocol`: whole runs and sat x aoi sweeps;
- :mod:`~fml_drake.bench.jobs`: their independent jobs, here or on a Dask cluster;
- :mod:`~fml_drake.bench.report`: reproductions files, ``metrics.csv``, ``summary.md``;
- :mod:`~fml_drake.bench.per_point`: the per-point figures of the CONDOR / PUMA evaluations
  (``per_point.csv``, ``per_point.md``);
- :mod:`~fml_drake.bench.figures`: per-shape figures, the overview sheet, the heat map;
- :mod:`~fml_drake.bench.cli`: ``fml-drake lasa``.

Units: millimetres and seconds throughout (the learner's cells are converted once,
by :func:`fml_drake.bench.methods.aoi_cells`).

Protocol
--------
This is the one place the protocol is written down; ``docs/lasa.md`` summarises it.

1. **Learning.** Every method learns from all 7 demonstrations of a shape
   at once, as one experience; the multi-pattern shapes are no exception.
2. **Reproductions.** One reproduction per demonstration, started at that
   demonstration's first point, with the goal at the origin (the mean of
   the demonstrations' last points). Each reproduction is scored against
   the demonstration it starts from, with every metric of
   :mod:`fml_drake.metrics`; figures are per-demonstration values, and the
   summary averages them per shape and then over shapes.
3. **FML grid.** The box around all 7 demonstrations, grown by
   :data:`~fml_drake.bench.methods.GRID_MARGIN_MM` (10 mm) on every side, split into square cells of
   :data:`~fml_drake.bench.methods.GRID_RESOLUTION_MM` (0.5 mm; an improved variant may set its own,
   :attr:`~fml_drake.bench.methods.FmlVariant.resolution_mm`). A *pixel* (px) is one of these cells. ``aoi`` is
   given in millimetres on the command line and to :func:`~fml_drake.bench.methods.fml_variants` and turned into
   whole cells (``round(aoi / resolution)``).
4. **FML, paper-faithful** (``fml-paper``, ``fml-paper-auto``): Algorithm 1
   with ``sat = 0.1`` and ``aoi = 5 mm`` (10 px), its RESCALE taken literally
   (the tube depth divided by the largest depth on the grid, learner option
   ``depth_scale="max"``). The paper gives 25 px of its
   own 500 x 300 map; LASA positions span at most 100 mm (every coordinate
   lies in [-50, 50] mm), so one of those pixels is at most 0.2 mm and 25 px
   at most 5 mm. ``fml-paper-auto`` adds auto-learning with the paper's
   threshold κ < 0.6; its 7 reproductions are planned in demonstration order
   on one learner, so a path learned automatically is there for the next
   start (the method as the paper uses it). A name ending in ``-auto`` marks
   a variant with auto-learning; those are left out of the win counts.
5. **FML, improved variants**: named learner configurations
   (:class:`~fml_drake.bench.methods.FmlVariant`: an :class:`~fml_drake.FmlConfig` and
   its grid's cell edge), listed and explained in :data:`~fml_drake.bench.methods.IMPROVED_VARIANTS`; one
   parameter set for all 30 shapes.
6. **Timing of FML paths** (for Vrmse and duration). A fast-marching path is
   geometric. The reproduction from demonstration *i*'s start is timed with
   that demonstration's speed profile over normalised arc length: at the
   fraction *u* of its own length the reproduction moves at the speed the
   demonstration had at the fraction *u* of its length. So its time is
   ``t(u) = (L_repro / L_demo) * t_demo(u)``: the same speed profile, and a
   duration proportional to its length (a shorter path takes less time).
7. **Peers** (settings fixed for every shape; see each class):
   - ``dmp``: a discrete DMP (``movement_primitives.dmp.DMP``, 50 weights per
     dimension, default gains) fitted to each demonstration in normalised
     time; the 7 weight vectors are averaged (the DMP of all the
     demonstrations), and each reproduction runs with the start of, and
     over the duration of, the demonstration it is scored against. A DMP has
     one forcing term, so on the multi-pattern shapes it blends the patterns.
   - ``promp``: a ProMP (``movement_primitives.promp.ProMP``, 30 weights per
     dimension) fitted by EM to the 7 demonstrations (every 10th sample,
     normalised time), conditioned on the start at phase 0 and the goal at
     phase 1 (variance 1e-6 mm²), the mean trajectory sampled at 1000 phases
     over the demonstration's duration.
   - ``gmr-ds``: a first-order dynamical system ``ẋ = E[ẋ | x]`` from a
     10-component GMM (``gmr.GMM``, k-means++ initialisation, seed 0, 100 EM
     iterations) on position and velocity (every 10th sample of all 7
     demonstrations), integrated with explicit Euler steps of the shape's
     sample interval from each start until it is within 0.5 mm of the goal
     or twice the longest demonstration's duration has passed. It has no
     convergence guarantee and may stop short of the goal; the metrics show
     it.
8. **Field Vrmse** is reported for the methods with a velocity field:
   ``gmr-ds`` (its regression) and FML, whose field at a point is the unit
   direction of ``-∇T`` times ``v_ref F``, with ``F`` the velocity map and one
   speed scale ``v_ref`` per shape, the demonstrations' mean speed divided by
   the mean of ``F`` over their samples. DMP and ProMP have no field (NaN).

Outputs of :func:`~fml_drake.bench.protocol.run_benchmark` (directory ``out``)
------------------------------------------------------------------------------
- ``metrics.csv``: one row per shape x method x demonstration: ``shape,
  method, demo`` then :data:`fml_drake.metrics.METRIC_NAMES` then
  ``auto_learned, status`` (``ok`` or the error text).
- ``summary.md``: per-method means over shapes, per-shape SEA and DTW
  winners and their counts, κ, failures, runtimes.
- ``per_point.csv`` and ``per_point.md``: per demonstration, DTW per point,
  Fréchet and time-indexed RMSE (mm) as the CONDOR and PUMA evaluations compute
  them (:mod:`~fml_drake.bench.per_point` states the formulas); means over all
  shapes and over the single-pattern ones.
- ``reproductions/<shape>.npz``: the data to recompute every metric (see
  :func:`~fml_drake.bench.report.save_reproductions`).
- ``figures/<shape>.png`` and ``figures/overview.png``.
- :func:`~fml_drake.bench.protocol.run_sweep` (``--sweep``): ``sweep/sweep_fml-paper.csv`` and
  ``sweep/sweep_fml-paper.png``, with the ``fml-paper`` and ``fml-narrow`` cells framed.
"""
