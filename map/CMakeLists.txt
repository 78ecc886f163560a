touchdown_library(td_map
  SOURCES batch_alignment.cc elevation_map.cc landing.cc snapshot.cc
  DEPS td_common)

# GIS export (GDAL, OpenCV) kept apart so the onboard map core needs neither.
touchdown_library(td_map_export
  SOURCES export.cc
  DEPS td_map opencv_imgcodecs opencv_imgproc
  PRIVATE_DEPS GDAL::GDAL)

touchdown_test(td_map_test SOURCES batch_alignment_test.cc elevation_map_test.cc landing_test.cc snapshot_test.cc DEPS td_map td_map_export GDAL::GDAL)
touchdown_benchmark(td_map_benchmark SOURCES map_benchmark.cc DEPS td_map)
