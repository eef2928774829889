"""`fwa-mj sweep`: Monte-Carlo and grid studies over a base scenario.

A sweep file (YAML, read by the same strict reader and schema builder as scenarios)::

    name: paper_spiral_robustness          # output file names (default: the file's stem)
    description: "..."
    scenario: ../paper_spiral_disturbed.yaml   # base scenario, relative to this file
    plant: reduced                         # optional: plant.kind of every sample
    controller: ladrc_mpc                  # optional: controller.kind of every sample
    duration_s: 10.0                       # optional: shorten every sample
    overrides: {divergence.max_position_error_m: 2.0}   # optional fixed dotted-key overrides
    samples: 200                           # draws (per grid cell when there is a grid)
    seed: 2024
    sampling: random                       # or latin_hypercube, sobol (scipy.stats.qmc)
    success_rmse_m: null                   # optional: a completed sample above it fails too
    worst: 5                               # worst cases listed per kind in the summary
    parameters:
      - {kind: uniform, key: plant.mass_scale, low: 0.8, high: 1.2}
      - {kind: normal, key: noise.position_sigma_m, mean: 0.0, std: 0.02, clip_low: 0.0}
      - {kind: uniform, key: "disturbance.force[0].amplitude", apply: scale, low: 0, high: 3}
      - {kind: grid, key: controller.kind, values: [ladrc_mpc, pid]}

Parameter keys are dotted scenario keys with list indices (``disturbance.force[0].amplitude``,
``plant.inertia_scale[2]``; quote them inside YAML's {...} flow style, where [ is special),
checked against the resolved base scenario (every default is written out there, so an index
reaches any vector element or any listed term; a wrong key gets the nearest valid one).
``apply: set`` (default) writes the drawn value (a number given to a vector key is broadcast to
every element); ``apply: scale`` multiplies the base value by it (each element of a vector). Grid
parameters span a cartesian product (the last one varies fastest); ``samples`` draws are made
in each cell, so a sweep has ``samples * prod(len(values))`` samples.

Determinism: sample i's numbers come from ``np.random.SeedSequence(seed).spawn(...)[i]``
(built directly as ``SeedSequence(seed, spawn_key=(i,))``), split into one child for the
parameter draws (one draw per random parameter, in file order) and one for the run's seed.
With ``sampling: latin_hypercube`` or ``sobol`` the uniform and normal parameters instead take
row ``i mod samples`` of one scrambled QMC design per grid cell, itself seeded from
``SeedSequence(seed, spawn_key=(MAX_SAMPLES + cell,))`` (disjoint from every sample's key) and
mapped through each parameter's inverse CDF; the run seed is the sample's as before.
Nothing depends on the global RNG, the order in which samples finish or the number of workers:
the CSV is byte-identical whatever runs it.

Files in the output folder, for a sweep named S:
  S.rows.jsonl     journal: a header line, then one finished row per line with its sha256,
                   flushed as it lands (an interrupted sweep resumes from it with --resume; a
                   damaged one is refused naming the lines, --resume --repair re-flies them)
  S.csv            one row per sample, sorted by index, no wall-clock columns
  S.summary.json   success rate, RMSE percentiles, worst cases with the command that reflies
                   each, failure dependence per parameter, timing
  S.summary.md     the same for people

The package, by job: :mod:`fwa_mj.sweep.study` (the file, its parameters and sampling),
:mod:`fwa_mj.sweep.execute` (flying: workers, Dask, journal, resume) and
:mod:`fwa_mj.sweep.summary` (rows, CSV, summary). Everything is importable from here.
"""

from __future__ import annotations

from fwa_mj.sweep.execute import (
    JOURNAL_VERSION,
    JournalDamaged,
    ProgressBar,
    SchedulerError,
    SweepOutcome,
    SweepRunError,
    benchmark_throughput,
    default_workers,
    fly_sample,
    run_sweep,
    sweep_paths,
)
from fwa_mj.sweep.study import (
    MAX_SAMPLES,
    PARAMETER_KINDS,
    GridParam,
    NormalParam,
    Parameter,
    Study,
    SweepConfig,
    UniformParam,
    load_sweep,
    sample_overrides,
    sample_scenario,
    sample_seqs,
    sample_values,
)
from fwa_mj.sweep.summary import (
    METRIC_COLUMNS,
    STATUSES,
    SUMMARY_VERSION,
    csv_text,
    failure_dependence,
    sample_row,
    summarize,
    summary_markdown,
)

__all__ = ["SweepConfig", "UniformParam", "NormalParam", "GridParam", "Study", "load_sweep",
           "sample_values", "sample_scenario", "run_sweep", "SweepOutcome", "fly_sample",
           "benchmark_throughput", "ProgressBar", "sweep_paths", "failure_dependence",
           "SUMMARY_VERSION", "STATUSES", "SweepRunError", "SchedulerError",
           # the rest of the package's public names
           "PARAMETER_KINDS", "Parameter", "MAX_SAMPLES", "sample_seqs", "sample_overrides",
           "METRIC_COLUMNS", "sample_row", "csv_text", "summarize", "summary_markdown",
           "default_workers", "JOURNAL_VERSION", "JournalDamaged"]

#: The name sample_seqs had before the split (tests import it).
_sample_seqs = sample_seqs
