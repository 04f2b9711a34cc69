"""gfm: dense correspondences between non-rigid 3D triangle meshes.

The toolkit's library from Python (docs/python.md): meshes, shapes with their Laplacian
basis and descriptors, the automatic and the learned matching pipelines of gfm-match,
ZoomOut, and the geodesic error of gfm-eval.

    import gfm
    result = gfm.match("a.off", "b.off")   # as `gfm-match a.off b.off out.map`
    result.T12                             # target vertex of each source vertex (0-based)
    result.C21                             # target -> source coefficients

Bad input raises gfm.InputError (a ValueError), a failed computation gfm.NumericalError
(an ArithmeticError), with the toolkit's messages. Long calls release the GIL.
"""

from ._gfm import (
    InputError,
    InternalError,
    LearnedModel,
    MatchResult,
    Mesh,
    NumericalError,
    PairErrors,
    Shape,
    __version__,
    default_cache_dir,
    fmap_from_pointmap,
    geodesic_error,
    get_num_threads,
    grid_rectangle,
    icosphere,
    match,
    permute_vertices,
    pointmap_from_fmap,
    read_map,
    read_matrix,
    read_mesh,
    read_vts,
    set_num_threads,
    synth_base_shape,
    synth_family,
    write_map,
    write_matrix,
    write_synth_dataset,
    zoomout,
)

__all__ = [
    "InputError",
    "InternalError",
    "LearnedModel",
    "MatchResult",
    "Mesh",
    "NumericalError",
    "PairErrors",
    "Shape",
    "__version__",
    "default_cache_dir",
    "fmap_from_pointmap",
    "geodesic_error",
    "get_num_threads",
    "grid_rectangle",
    "icosphere",
    "match",
    "permute_vertices",
    "pointmap_from_fmap",
    "read_map",
    "read_matrix",
    "read_mesh",
    "read_vts",
    "set_num_threads",
    "synth_base_shape",
    "synth_family",
    "write_map",
    "write_matrix",
    "write_synth_dataset",
    "zoomout",
]
