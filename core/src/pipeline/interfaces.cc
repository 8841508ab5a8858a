#include "posevote/pipeline/interfaces.h"

namespace posevote::pipeline {
// Key functions: the interfaces' vtables and typeinfo live in libposevote_core only.
FieldPredictor::~FieldPredictor() = default;
Voter::~Voter() = default;
PoseSolver::~PoseSolver() = default;
PoseRefiner::~PoseRefiner() = default;
}  // namespace posevote::pipeline
