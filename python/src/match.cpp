// gfm.match (what gfm-match does for one pair, apps/gfm_match.cpp), gfm.zoomout, the point
// maps and functional maps of two shapes (fmaps/pointmap.h), and gfm.LearnedModel
// (match/learned.h).
//
// Direction, as in the toolkit (pointmap.h): T12 has one entry per source vertex, the
// 0-based target vertex it matches; C21 (k by k) carries target coefficients to source
// coefficients, the map whose point map is T12.
#include <algorithm>
#include <chrono>
#include <variant>

#include "bindings.h"
#include "gfm/fmaps/pointmap.h"
#include "gfm/match/pipeline.h"
#include "gfm/match/refine.h"
#include "gfm/nn/geomfmaps.h"
#include "gfm/util/error.h"
#include "gfm/util/names.h"

namespace gfm::python {

namespace {

// What gfm.match returns: the library's result, and the adaptation's losses (--adapt).
struct Match {
  MatchResult result;
  bool adapted = false;
  AdaptReport adapt;
};

// zoomout_samples: "auto" or a count >= 0 (gfm-match --zoomout-samples).
int zoomout_samples_from(const py::handle& value) {
  if (py::isinstance<py::str>(value)) {
    const std::string text = value.cast<std::string>();
    if (text == "auto") return kZoomOutAutoSamples;
    throw InputError("zoomout_samples '" + text + "': expected 'auto', 0 (exact) or a sample count");
  }
  if (!py::isinstance<py::int_>(value) || py::isinstance<py::bool_>(value))
    throw InputError("zoomout_samples: expected 'auto', 0 (exact) or a sample count");
  const long v = value.cast<long>();
  if (v < 0 || v > 100000000)
    throw InputError("zoomout_samples " + std::to_string(v) + ": expected 'auto', 0 (exact) or a sample count");
  return static_cast<int>(v);
}

// A model given to gfm.match: a gfm.LearnedModel, or a path read for this call.
struct ModelInput {
  Model* model = nullptr;
  std::string path;
  bool given() const { return model || !path.empty(); }
};
ModelInput model_input(const py::handle& object) {
  ModelInput in;
  if (object.is_none()) return in;
  if (py::isinstance<Model>(object))
    in.model = &object.cast<Model&>();
  else if (py::isinstance<py::str>(object) || py::hasattr(object, "__fspath__"))
    in.path = object.cast<std::filesystem::path>().string();
  else
    throw py::type_error("model: expected a gfm.LearnedModel or the path of a model file");
  return in;
}

// Runs fn(model) with the model's lock held and the given batch-norm statistics, which are
// put back afterwards (the lock is taken without the GIL, which is never taken under it).
template <typename Fn>
auto with_model(Model& m, std::optional<BatchNormStatistics> statistics, Fn&& fn) {
  const std::lock_guard<std::mutex> lock(m.mutex);
  const BatchNormStatistics use = statistics.value_or(m.statistics);
  m.model.use_statistics(use);
  struct Restore {
    Model& held;
    ~Restore() { held.model.use_statistics(held.statistics); }
  } restore{m};
  return fn(m.model);
}

// Everything gfm.match takes, as gfm-match's options name it.
struct MatchArgs {
  MatchOptions match;
  std::optional<std::string> zoomout;  // None: 20:80:1, or K:max(100, K):1 with a model
  bool no_zoomout = false;
  std::optional<BatchNormStatistics> batch_norm;
  Extraction extract = Extraction::Fmap;
  AdaptOptions adapt;
  std::string up = "y", source_up, target_up;
  ShapeOptions shape;
  int threads = 0;
};

// gfm-match SOURCE TARGET for one pair (MatchTool::prepare and match_pair), without the GIL.
Match run_match(const ShapeInput& source, const ShapeInput& target, const ModelInput& model_in, MatchArgs a) {
  const ThreadCount use(a.threads);
  MatchOptions& mo = a.match;
  ShapeOptions& so = a.shape;
  for (const std::string* axis : {&a.up, &a.source_up, &a.target_up}) rotation_to_y_up(*axis);
  mo.zoomout = !a.no_zoomout;
  if (mo.zoomout) {
    mo.schedule = parse_zoomout_schedule(a.zoomout.value_or("20:80:1"));
    so.k = std::max(so.k, mo.schedule.k1);
  }
  so.k = std::max(so.k, mo.k);
  std::optional<Model> read;  // the model file of this call
  Model* model = model_in.model;
  if (!model_in.path.empty()) model = &read.emplace(LearnedModel(model_in.path), model_in.path);
  if (model) {
    so.k = std::max(so.k, model->model.config().eigs_needed());
    if (mo.zoomout && !a.zoomout) {
      mo.schedule = ZoomOutSchedule{model->model.k(), std::max(100, model->model.k()), 1};
      so.k = std::max(so.k, mo.schedule.k1);
    }
  }
  validate_zoomout_samples(mo);
  std::optional<Shape> made1, made2;
  const Shape& s1 = resolve_shape(source, so, a.source_up, made1);
  const Shape& s2 = resolve_shape(target, so, a.target_up, made2);
  Match out;
  // T12 over the files' vertex ids (a welded seam, mesh.h), as gfm-match writes it.
  auto file_ids = [&](Match& m) {
    m.result.T12 = map_to_input_ids(m.result.T12, s1.input_to_vertex, s2.input_to_vertex);
    return std::move(m);
  };
  if (!model) {
    out.result = match_shapes(s1, s2, mo);
    return file_ids(out);
  }
  out.result = with_model(*model, a.batch_norm, [&](const LearnedModel& m) {
    std::optional<LearnedModel> adapted;
    if (a.adapt.steps > 0) {
      adapted.emplace(m.adapted(s1, s2, a.adapt, &out.adapt));
      out.adapted = true;
    }
    const LearnedModel& used = adapted ? *adapted : m;
    return a.extract == Extraction::Features ? match_shapes_by_features(s1, s2, used, mo)
                                             : match_shapes_with_model(s1, s2, used, mo);
  });
  return file_ids(out);
}

void bind_match_function(py::module_& m) {
  const MatchOptions d;
  const AdaptOptions ad;
  m.def(
      "match",
      [](const py::handle& source, const py::handle& target, const py::handle& model, int k,
         const std::string& descriptors, int num_descriptors, int descriptor_eigs, double lambda, double orient,
         int orient_descriptors, const std::optional<std::string>& zoomout, const py::handle& zoomout_samples,
         bool no_zoomout, const std::optional<std::string>& batch_norm, const std::string& extract, int adapt,
         double adapt_lr, std::uint64_t adapt_seed, const std::string& up, const std::optional<std::string>& source_up,
         const std::optional<std::string>& target_up, int k_store, const std::string& mass,
         const std::optional<std::string>& cache_dir, bool cache, bool triangulate, bool allow_components,
         bool allow_non_manifold, int threads) {
        MatchArgs a;
        a.match.k = k;
        a.match.descriptors = enum_parse<DescriptorType>(descriptors);
        a.match.num_descriptors = num_descriptors;
        a.match.descriptor_eigs = descriptor_eigs;
        a.match.lambda = lambda;
        a.match.orient = orient;
        a.match.orient_descriptors = orient_descriptors;
        a.match.zoomout_samples = zoomout_samples_from(zoomout_samples);
        a.zoomout = zoomout;
        a.no_zoomout = no_zoomout;
        if (batch_norm) a.batch_norm = enum_parse<BatchNormStatistics>(*batch_norm);
        a.extract = enum_parse<Extraction>(extract);
        a.adapt.steps = adapt;
        a.adapt.lr = adapt_lr;
        a.adapt.seed = adapt_seed;
        a.up = up;
        a.source_up = source_up.value_or(up);
        a.target_up = target_up.value_or(up);
        a.shape = shape_options(k_store, mass, cache_dir, cache,
                                mesh_policy(triangulate, allow_components, allow_non_manifold));
        a.threads = threads;
        const ModelInput mi = model_input(model);
        if (!mi.given() && (batch_norm || extract != "fmap" || adapt != 0))
          throw InputError("batch_norm, extract and adapt need a model (model=...)");
        if (adapt < 0 || adapt > 10000) throw InputError("adapt " + std::to_string(adapt) + ": expected 0 to 10000");
        const ShapeInput s1 = shape_input(source, "source"), s2 = shape_input(target, "target");
        py::gil_scoped_release release;
        return run_match(s1, s2, mi, std::move(a));
      },
      py::arg("source"), py::arg("target"), py::kw_only(), py::arg("model") = py::none(), py::arg("k") = d.k,
      py::arg("descriptors") = enum_name(d.descriptors), py::arg("num_descriptors") = d.num_descriptors,
      py::arg("descriptor_eigs") = d.descriptor_eigs, py::arg("lambda_") = d.lambda, py::arg("orient") = d.orient,
      py::arg("orient_descriptors") = d.orient_descriptors, py::arg("zoomout") = py::none(),
      py::arg("zoomout_samples") = "auto", py::arg("no_zoomout") = false, py::arg("batch_norm") = py::none(),
      py::arg("extract") = enum_name(Extraction::Fmap), py::arg("adapt") = ad.steps, py::arg("adapt_lr") = ad.lr,
      py::arg("adapt_seed") = ad.seed, py::arg("up") = "y", py::arg("source_up") = py::none(),
      py::arg("target_up") = py::none(), py::arg("k_store") = ShapeOptions().k, py::arg("mass") = "lumped",
      py::arg("cache_dir") = py::none(), py::arg("cache") = true, py::arg("triangulate") = true,
      py::arg("allow_components") = false, py::arg("allow_non_manifold") = false, py::arg("threads") = 0,
      "Dense correspondence from source to target, as gfm-match SOURCE TARGET computes it (same options, same "
      "defaults; docs/python.md). source, target: gfm.Shape, gfm.Mesh or mesh paths. Returns a gfm.MatchResult: "
      "T12[i] is the 0-based target vertex of source vertex i; C21 maps target coefficients to source "
      "coefficients.");

  py::class_<Match>(m, "MatchResult", "What gfm.match returns (arrays are read-only views).")
      .def_property_readonly(
          "T12", [](const Match& r) -> const Eigen::VectorXi& { return r.result.T12; },
          "int32, one entry per source vertex: the 0-based index of its target vertex.")
      .def_property_readonly(
          "C21", [](const Match& r) -> const Eigen::MatrixXd& { return r.result.C21; },
          "The final functional map, target coefficients -> source coefficients (k1 by k1 after ZoomOut).")
      .def_property_readonly(
          "C21_init", [](const Match& r) -> const Eigen::MatrixXd& { return r.result.C21_init; },
          "The map before refinement (descriptors' or the model's, k by k).")
      .def_property_readonly("seconds_descriptors", [](const Match& r) { return r.result.seconds_descriptors; })
      .def_property_readonly("seconds_fmap", [](const Match& r) { return r.result.seconds_fmap; })
      .def_property_readonly("seconds_zoomout", [](const Match& r) { return r.result.seconds_zoomout; })
      .def_property_readonly(
          "zoomout_samples", [](const Match& r) { return r.result.zoomout_samples; },
          "The samples ZoomOut ran with (0: exact, or no ZoomOut).")
      .def_property_readonly("faces_reoriented", [](const Match& r) { return r.result.faces_reoriented; })
      .def_property_readonly(
          "adapt_losses",
          [](const Match& r) -> py::object {
            if (!r.adapted) return py::none();
            return py::make_tuple(r.adapt.loss_before, r.adapt.loss_after);
          },
          "With adapt > 0: the pair's unsupervised loss (before, after) the steps; else None.")
      .def(
          "__iter__",
          [](const py::object& self) { return py::iter(py::make_tuple(self.attr("T12"), self.attr("C21"))); },
          "T12, C21 = gfm.match(...)");
}

// Shapes for the functions below: Shapes only (their bases are used in place).
const Shape& as_shape(const py::handle& object, const char* role) {
  if (!py::isinstance<Shape>(object))
    throw py::type_error(std::string(role) + ": expected a gfm.Shape (its basis is needed)");
  return object.cast<const Shape&>();
}

void bind_fmaps(py::module_& m) {
  m.def(
      "zoomout",
      [](const py::handle& source, const py::handle& target, const Eigen::MatrixXd& C21, const std::string& schedule,
         const py::handle& samples, int threads) {
        const Shape& s1 = as_shape(source, "source");
        const Shape& s2 = as_shape(target, "target");
        MatchOptions o;
        o.zoomout = true;
        o.schedule = parse_zoomout_schedule(schedule);
        o.zoomout_samples = zoomout_samples_from(samples);
        Match r;
        r.result.C21_init = C21;
        py::gil_scoped_release release;
        const ThreadCount use(threads);
        refine_match(r.result, s1, s2, o);
        return r;
      },
      py::arg("source"), py::arg("target"), py::arg("C21"), py::kw_only(), py::arg("schedule") = "20:80:1",
      py::arg("samples") = "auto", py::arg("threads") = 0,
      "ZoomOut from C21 (target -> source coefficients, at least k0 by k0), as gfm.match refines: a "
      "gfm.MatchResult with the k1 by k1 C21 and its point map T12. samples: 'auto', 0 (exact) or a count "
      "(gfm-match --zoomout-samples).");
  m.def(
      "pointmap_from_fmap",
      [](const py::handle& source, const py::handle& target, const Eigen::MatrixXd& C21) {
        const Shape& s1 = as_shape(source, "source");
        const Shape& s2 = as_shape(target, "target");
        if (C21.cols() > s2.basis.size() || C21.rows() > s1.basis.size())
          throw InputError("pointmap_from_fmap: C21 is " + std::to_string(C21.rows()) + " by " +
                           std::to_string(C21.cols()) + " but the bases have " + std::to_string(s1.basis.size()) +
                           " (source) and " + std::to_string(s2.basis.size()) + " (target) eigenpairs");
        py::gil_scoped_release release;
        return pointmap_from_fmap(C21, s2.basis.evecs, s1.basis.evecs);
      },
      py::arg("source"), py::arg("target"), py::arg("C21"),
      "T12 (a target vertex for every source vertex) from C21 (target -> source coefficients).");
  m.def(
      "fmap_from_pointmap",
      [](const py::handle& source, const py::handle& target, const py::handle& T12, int k) {
        const Shape& s1 = as_shape(source, "source");
        const Shape& s2 = as_shape(target, "target");
        const Eigen::VectorXi T = index_vector(T12, s2.num_vertices(), "fmap_from_pointmap: T12");
        if (T.size() != s1.num_vertices())
          throw InputError("fmap_from_pointmap: T12 has " + std::to_string(T.size()) + " entries for " +
                           std::to_string(s1.num_vertices()) + " source vertices");
        if (k < 1 || k > std::min(s1.basis.size(), s2.basis.size()))
          throw InputError("fmap_from_pointmap: k = " + std::to_string(k) + " exceeds the bases");
        py::gil_scoped_release release;
        return fmap_from_pointmap(T, s2.basis.evecs, s1.basis.evecs, s1.mass, k, k);
      },
      py::arg("source"), py::arg("target"), py::arg("T12"), py::arg("k"),
      "C21 (k by k, target -> source coefficients) of the point map T12.");
}

void bind_model(py::module_& m) {
  py::class_<Model>(m, "LearnedModel",
                    "A trained model (gfm-train's model.gfm). One call at a time runs on a model: calls from "
                    "several threads wait for each other.")
      .def(py::init([](const std::filesystem::path& path, const std::string& batch_norm) {
             const BatchNormStatistics s = enum_parse<BatchNormStatistics>(batch_norm);
             std::unique_ptr<Model> model;
             {
               py::gil_scoped_release release;
               model = std::make_unique<Model>(LearnedModel(path.string()), path.string());
             }
             model->model.use_statistics(s);  // refused for a model without them
             model->statistics = s;
             return model;
           }),
           py::arg("path"), py::arg("batch_norm") = enum_name(BatchNormStatistics::Shape),
           "Reads a model file (gfm.InputError naming it when it is missing, damaged or not a model); batch_norm: "
           "'shape' (each shape's own statistics) or 'population' (the training population's, stored in the "
           "model; gfm-match --batch-norm).")
      .def_readonly("path", &Model::path)
      .def_property_readonly(
          "k", [](const Model& mo) { return mo.model.k(); }, "Size of the layer's functional map.")
      .def_property_readonly(
          "eigs_needed", [](const Model& mo) { return mo.model.config().eigs_needed(); },
          "The eigenpairs a shape's basis needs for the model.")
      .def_property_readonly(
          "backbone", [](const Model& mo) { return std::string(enum_name(mo.model.config().backbone)); },
          "The feature extractor's kind.")
      .def_property_readonly("has_population", [](const Model& mo) { return mo.model.has_population(); })
      .def_property(
          "batch_norm", [](const Model& mo) { return std::string(enum_name(mo.statistics)); },
          [](Model& mo, const std::string& name) {
            const BatchNormStatistics s = enum_parse<BatchNormStatistics>(name);
            py::gil_scoped_release release;
            const std::lock_guard<std::mutex> lock(mo.mutex);
            mo.model.use_statistics(s);
            mo.statistics = s;
          },
          "Batch norm's statistics at matching time: 'shape' or 'population'.")
      .def(
          "vertex_features",
          [](Model& mo, const Shape& s, int threads) {
            py::gil_scoped_release release;
            const ThreadCount use(threads);
            return with_model(mo, std::nullopt, [&](const LearnedModel& lm) { return lm.vertex_features(s); });
          },
          py::arg("shape"), py::kw_only(), py::arg("threads") = 0,
          "The learned features at the shape's vertices, n by d (the basis needs eigs_needed eigenpairs).")
      .def(
          "coefficients",
          [](Model& mo, const Shape& s, int threads) {
            py::gil_scoped_release release;
            const ThreadCount use(threads);
            return with_model(mo, std::nullopt, [&](const LearnedModel& lm) { return lm.coefficients(s); });
          },
          py::arg("shape"), py::kw_only(), py::arg("threads") = 0,
          "The spectral coefficients of the learned features, (M Phi)^T F on the first k eigenfunctions, k by d.")
      .def(
          "adapted",
          [](Model& mo, const Shape& source, const Shape& target, int steps, double lr, std::uint64_t seed,
             int threads) {
            AdaptOptions o;
            o.steps = steps;
            o.lr = lr;
            o.seed = seed;
            AdaptReport report;
            std::unique_ptr<Model> out;
            {
              py::gil_scoped_release release;
              const ThreadCount use(threads);
              LearnedModel a = with_model(
                  mo, std::nullopt, [&](const LearnedModel& lm) { return lm.adapted(source, target, o, &report); });
              out = std::make_unique<Model>(std::move(a), mo.path);
              out->statistics = mo.statistics;
            }
            return py::make_tuple(py::cast(std::move(out)), report.loss_before, report.loss_after);
          },
          py::arg("source"), py::arg("target"), py::arg("steps"), py::kw_only(), py::arg("lr") = AdaptOptions().lr,
          py::arg("seed") = AdaptOptions().seed, py::arg("threads") = 0,
          "A copy adapted to the pair by `steps` Adam steps on its unsupervised loss (gfm-match --adapt): "
          "(model, loss_before, loss_after). This model is not changed.")
      .def("__repr__", [](const Model& mo) {
        return "gfm.LearnedModel('" + mo.path + "', k = " + std::to_string(mo.model.k()) + ")";
      });
}

}  // namespace

void bind_match(py::module_& m) {
  bind_model(m);  // first: gfm.match's signature names its type
  bind_match_function(m);
  bind_fmaps(m);
}

}  // namespace gfm::python
