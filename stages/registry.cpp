#include "stages/registry.h"

#include "pipeline/errors.h"
#include "stages/assemble/assemble_stage.h"
#include "stages/export/export_stage.h"
#include "stages/ingest/ingest_stage.h"
#include "stages/preprocess/preprocess_stage.h"
#include "stages/segment/segment_stage.h"
#include "stages/tetrahedralize/tetrahedralize_stage.h"

namespace psm {

std::vector<std::unique_ptr<Stage>> pipeline_stages() {
  std::vector<std::unique_ptr<Stage>> s;
  s.push_back(std::make_unique<IngestStage>());
  s.push_back(std::make_unique<PreprocessStage>());
  s.push_back(std::make_unique<SegmentStage>());
  s.push_back(std::make_unique<AssembleStage>());
  s.push_back(std::make_unique<TetrahedralizeStage>());
  s.push_back(std::make_unique<ExportStage>());
  return s;
}

std::vector<std::unique_ptr<Stage>> stages_up_to(const std::string& last) {
  auto all = pipeline_stages();
  std::vector<std::unique_ptr<Stage>> out;
  for (auto& s : all) {
    const bool stop = s->name() == last;
    out.push_back(std::move(s));
    if (stop) return out;
  }
  throw UsageError("unknown stage '" + last + "'");
}

}  // namespace psm
