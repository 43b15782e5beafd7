"""Levenberg-Marquardt for sparse, block-structured least squares: ``solve_least_squares``.
Lives here: parameter blocks, manifolds, residual groups, losses, linear solvers (dense, sparse,
the Schur complement), covariances. Not here: calibration, pose refinement, bundle adjustment.
"""

from camgeo.optim.check import JacobianCheck, JacobianError, check_jacobians
from camgeo.optim.linear import (
    LINEAR_SOLVERS,
    BlockLayout,
    HessianBlocks,
    NormalEquations,
    Pattern,
    solve_dense,
    solve_sparse,
)
from camgeo.optim.lm import (
    Covariance,
    IterationRecord,
    LeastSquaresResult,
    Termination,
    solve_least_squares,
)
from camgeo.optim.losses import (
    LOSSES,
    ArctanLoss,
    CauchyLoss,
    HuberLoss,
    Loss,
    SigmaConsensusLoss,
    SoftL1Loss,
    TrivialLoss,
    TukeyLoss,
    make_loss,
)
from camgeo.optim.manifolds import Euclidean, Manifold, SE3Manifold, SO3Manifold
from camgeo.optim.problem import Evaluation, ParameterBlock, Problem, ResidualGroup

__all__ = [
    "ArctanLoss",
    "BlockLayout",
    "CauchyLoss",
    "Covariance",
    "Euclidean",
    "Evaluation",
    "HessianBlocks",
    "HuberLoss",
    "IterationRecord",
    "JacobianCheck",
    "JacobianError",
    "LINEAR_SOLVERS",
    "LOSSES",
    "LeastSquaresResult",
    "Loss",
    "Manifold",
    "NormalEquations",
    "ParameterBlock",
    "Pattern",
    "Problem",
    "ResidualGroup",
    "SE3Manifold",
    "SO3Manifold",
    "SigmaConsensusLoss",
    "SoftL1Loss",
    "Termination",
    "TrivialLoss",
    "TukeyLoss",
    "check_jacobians",
    "make_loss",
    "solve_dense",
    "solve_least_squares",
    "solve_schur",
    "solve_sparse",
]


def __getattr__(name: str):
    # The Schur solver imports scipy.linalg and scipy.sparse: imported on first use.
    if name == "solve_schur":
        # the Schur solver imports scipy.linalg and scipy.sparse: imported on first use
        from camgeo.optim.schur import solve_schur

        return solve_schur
    if name in ("SO3", "SE3"):
        # deprecated names: the manifolds module (loaded above) warns and returns the new class
        from camgeo.optim import manifolds

        return getattr(manifolds, name)
    raise AttributeError(f"module 'camgeo.optim' has no attribute {name!r}")
