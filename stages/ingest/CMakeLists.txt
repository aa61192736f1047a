# ITK translation units go to psmesh_itk, everything else to psmesh_lib.
target_sources(psmesh_itk PRIVATE read_image_file.cpp read_metaimage.cpp read_dicom.cpp write_volume.cpp)
target_sources(psmesh_lib PRIVATE read_exam.cpp read_seeds.cpp validate_seeds.cpp ingest_stage.cpp)
