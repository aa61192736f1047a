target_sources(psmesh_itk PRIVATE smooth.cpp)
target_sources(psmesh_lib PRIVATE diffusion.cpp resample.cpp roi.cpp preprocess.cpp preprocess_stage.cpp)
