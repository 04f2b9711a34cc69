// A program outside the project that uses the installed library: it matches two meshes with
// the automatic pipeline (WKS descriptors, a functional map, ZoomOut) and writes the point
// map, line i the vertex of the target matched to vertex i of the source.
// Usage: match_two SOURCE TARGET [OUT.map]
#include <algorithm>
#include <exception>
#include <iostream>

#include <gfm/data/correspondence.h>
#include <gfm/match/pipeline.h>
#include <gfm/spectral/shape.h>

int main(int argc, char** argv) {
  if (argc != 3 && argc != 4) {
    std::cerr << "usage: match_two SOURCE TARGET [OUT.map]\n";
    return 2;
  }
  try {
    const gfm::MatchOptions options;  // the defaults of gfm-match
    // Each shape stores as many eigenpairs as the last ZoomOut step uses.
    gfm::ShapeOptions shape_options;
    shape_options.k = std::max({shape_options.k, options.k, options.schedule.k1});
    const gfm::Shape source = gfm::load_shape(argv[1], shape_options);
    const gfm::Shape target = gfm::load_shape(argv[2], shape_options);
    const gfm::MatchResult result = gfm::match_shapes(source, target, options);

    std::cout << source.name << " (" << source.num_vertices() << " vertices) -> " << target.name << " ("
              << target.num_vertices() << " vertices)\n";
    for (int i = 0; i < std::min<int>(5, static_cast<int>(result.T12.size())); ++i)
      std::cout << "  vertex " << i << " -> " << result.T12[i] << "\n";
    if (argc == 4) {
      gfm::write_map(argv[3], result.T12);
      std::cout << "wrote " << argv[3] << "\n";
    }
  } catch (const std::exception& e) {
    std::cerr << "match_two: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
