# The segment stage (METHOD.md §1-3): quad-spheres, feature predicates, correspondence search, Laplacian deformation.
target_sources(psmesh_lib PRIVATE quad_sphere.cpp contact_closing.cpp laplacian.cpp features.cpp correspondence.cpp displacement.cpp self_intersection.cpp intermesh.cpp rasterize.cpp intersection_guard.cpp deform.cpp organ_mask.cpp segment_stage.cpp)
