#pragma once
#include "pipeline/stage.h"

namespace psm {

//! Reads the exam and the seeds, validates the seeds against the exam. Fills PipelineData::exam and ::seeds.
class IngestStage final : public Stage {
 public:
  std::string name() const override { return "ingest"; }
  std::string summary() const override {
    return "read the exam (NIfTI, NRRD, MetaImage, DICOM) and the seeds (Markups JSON, CSV, --seed) into LPS mm";
  }
  void check_preconditions(const PipelineData& data) const override;
  void run(PipelineData& data, StageContext& ctx) const override;
};

}  // namespace psm
