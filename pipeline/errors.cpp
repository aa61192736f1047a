#include "pipeline/errors.h"

namespace psm {

const char* exit_code_name(ExitCode code) {
  switch (code) {
    case ExitCode::Ok: return "ok";
    case ExitCode::Internal: return "internal";
    case ExitCode::Usage: return "usage";
    case ExitCode::Config: return "config";
    case ExitCode::InputNotFound: return "input-not-found";
    case ExitCode::InputUnreadable: return "input-unreadable";
    case ExitCode::InvalidExam: return "invalid-exam";
    case ExitCode::InvalidDicom: return "invalid-dicom";
    case ExitCode::InvalidSeeds: return "invalid-seeds";
    case ExitCode::OutputError: return "output-error";
    case ExitCode::PreconditionFailed: return "precondition-failed";
    case ExitCode::SolverError: return "solver-error";
    case ExitCode::TopologyError: return "topology-error";
    case ExitCode::Cancelled: return "cancelled";
    case ExitCode::BatchIncomplete: return "batch-incomplete";
    case ExitCode::ResourceLimit: return "resource-limit";
    case ExitCode::Timeout: return "timeout";
  }
  return "unknown";
}

}  // namespace psm
