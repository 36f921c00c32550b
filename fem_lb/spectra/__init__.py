"""Laplace-Beltrami and volume Laplacian eigenpairs (SLEPc), verified by inertia."""

from fem_lb.spectra.laplace_beltrami import (
    EPS_PREFIX,
    INERTIA_PREFIX,
    RETRY_KEYS,
    Eigensolve,
    LaplaceBeltrami,
    eigenpairs,
)
from fem_lb.spectra.spectrum import (
    CLUSTER_RTOL,
    Spectrum,
    SpectrumError,
    as_spectrum,
    clusters_of,
    replace_eigenpairs,
)
from fem_lb.spectra.volume import (
    VolumeLaplacian,
    volume_eigenpairs,
)

__all__ = [
    "CLUSTER_RTOL",
    "EPS_PREFIX",
    "Eigensolve",
    "INERTIA_PREFIX",
    "LaplaceBeltrami",
    "RETRY_KEYS",
    "Spectrum",
    "SpectrumError",
    "VolumeLaplacian",
    "as_spectrum",
    "clusters_of",
    "eigenpairs",
    "replace_eigenpairs",
    "volume_eigenpairs",
]
