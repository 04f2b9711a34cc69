// Benchmark of the feature extractor (KPFCNN<float>) and of one training step
// (GeomFmaps<float>::loss with its gradient on one pair, plus an Adam step), with the inputs
// exported so that the PyTorch peer (bench/torch_kpfcnn.py) computes the same function with the
// same weights.
//
//   bench_network gemm [--reps R]
//       Plain Eigen float GEMM (row-major, as the network's features) on 1 thread and on 2
//       threads (the library's own row-block split, detail::parallel_gemm), GFLOP/s.
//   bench_network time SOURCE TARGET [common options]
//       Median of R runs of: network forward, network forward + backward (output gradient R
//       random), training step (zeroed gradients, loss + gradient, Adam step). Peak memory.
//   bench_network shapes SOURCE TARGET [common options]
//       Median of R network calls (forward, backward) over 1, 2, 4 and 8 shapes (SOURCE and
//       TARGET in turn): the intercept of time against shapes is a cost per call.
//   bench_network breakdown SOURCE TARGET [common options]
//       The network's passes with a layer probe attached (gfm/nn/probe.h; checked to change no
//       bit), each layer timed, per layer kind and per layer, GEMM FLOPs and GFLOP/s, beside
//       the same passes without the probe; every KPConv's GEMMs are also timed alone on its
//       cached G so that the gather / scatter part shows.
//   bench_network export SOURCE TARGET --out DIR [common options]
//       Writes the stacked pyramid of the pair, the kernels, the weights, the input features
//       and an output gradient R (raw little-endian arrays + manifest.json) and gfm's float
//       output and weight gradient on them.
//   bench_network double DIR
//       Reads DIR back, runs KPFCNN<double> on those inputs (float weights widened) and writes
//       out64.f64 and grads64.f64 (d sum(R * out) / d weights) for the autograd cross-check.
//
// Common options: --widths 32,64,128,256,512  --reps R (5)  --k K (30)  --cache DIR
//   --calib A.off,B.off,...  shapes whose uncropped pyramids calibrate the neighbour limits
//                            (fraction 0.8, as training does); default SOURCE and TARGET
//   --threads T              OpenMP threads (default: the OpenMP default)
//   --keep-freed-memory      the allocator keeps freed blocks, as the tools have it
//                            (gfm/util/memory.h); default: glibc's own behaviour
// Output: one JSON line on stdout per mode; breakdown also writes a markdown table (--md FILE).
//
// Memory: malloc/free are interposed in this executable and count the live heap bytes
// (malloc_usable_size), so a step's own allocations are measured exactly: the peak of live
// bytes during the step minus the live bytes before it. The process's peak RSS and the rise of
// RSS over the run (the measure the PyTorch peer can use) are reported too.
#include "common.h"

using namespace bench;

int main(int argc, char** argv) {
  try {
    Options o;
    std::vector<std::string> pos;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto next = [&]() -> std::string {
        if (i + 1 >= argc) throw std::invalid_argument(a + " needs a value");
        return argv[++i];
      };
      if (a == "--widths")
        o.widths = parse_ints(next());
      else if (a == "--reps")
        o.reps = std::max(1, std::stoi(next()));
      else if (a == "--k")
        o.k = std::stoi(next());
      else if (a == "--cache")
        o.cache = next();
      else if (a == "--calib")
        o.calib = parse_list(next());
      else if (a == "--out")
        o.out = next();
      else if (a == "--md")
        o.md = next();
      else if (a == "--threads")
        o.nthreads = std::stoi(next());
      else if (a == "--keep-freed-memory")
        o.keep_freed = true;
      else if (!a.empty() && a[0] == '-')
        throw std::invalid_argument("unknown option " + a);
      else
        pos.push_back(a);
    }
    if (pos.empty()) throw std::invalid_argument("usage: bench_network gemm|time|shapes|breakdown|export|double ...");
    o.mode = pos[0];
    if (o.keep_freed && !gfm::keep_freed_memory())
      throw std::runtime_error("the allocator refused to keep freed memory");
#ifdef _OPENMP
    if (o.nthreads > 0) omp_set_num_threads(o.nthreads);
#endif
    if (o.mode == "gemm") {
      run_gemm(o);
    } else if (o.mode == "double") {
      if (pos.size() != 2) throw std::invalid_argument("usage: bench_network double DIR");
      run_double(pos[1]);
    } else {
      if (pos.size() != 3) throw std::invalid_argument("usage: bench_network " + o.mode + " SOURCE TARGET [options]");
      o.source = pos[1];
      o.target = pos[2];
      if (o.mode == "time")
        run_time(o);
      else if (o.mode == "shapes")
        run_shapes(o);
      else if (o.mode == "breakdown")
        run_breakdown(o);
      else if (o.mode == "export")
        run_export(o);
      else
        throw std::invalid_argument("unknown mode " + o.mode);
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_network: %s\n", e.what());
    return 1;
  }
}
