#pragma once
// `optrack pipeline`: the paper end to end on the simulated cell (issue 6): identification of
// the bar (sim::run_identification) -> pure and derivative-weighted time-optimal plans of the
// identified path for the IRB140 -> PVC tracking of the weighted plan, with a table next to
// the paper's numbers.

namespace optrack::cli {

/// optrack pipeline [--bar FILE|preset:paper] [--derivative-weight W] [--out DIR]
///                  [--seed N] [--payload-kg M] [--inertia-error F] [--ring-gap-mm G]
/// Exit 0: every stage succeeded; 2: bad input; 3: a stage failed (reported, artefacts of the
/// stages before it written).
int run_pipeline(int argc, char** argv);

}  // namespace optrack::cli
