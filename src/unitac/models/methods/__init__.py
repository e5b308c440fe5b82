"""The methods, one registry: one class per file under the `Method` ABC, each with its typed
config beside it (see `unitac.models.methods.base`).

Importing this package registers every method, in the order of the demo's tables: the order
of the imports below (kept by hand, so not sorted).
"""

# isort: skip_file

from . import paper_regression as _paper_regression  # noqa: F401  (registers)
from . import paper_classification as _paper_classification  # noqa: F401
from . import knn_classifier as _knn_classifier  # noqa: F401
from . import knn_regressor as _knn_regressor  # noqa: F401
from . import model_based as _model_based  # noqa: F401
from . import unitac as _unitac  # noqa: F401
from .base import BundleParts as BundleParts
from .base import FitContext as FitContext
from .base import Method as Method
from .base import MethodConfig as MethodConfig
from .base import Prediction as Prediction
from .base import get_method as get_method
from .base import live_method_names as live_method_names
from .base import method_names as method_names
from .base import register as register
from .knn_classifier import KnnClassifierConfig as KnnClassifierConfig
from .knn_regressor import KnnRegressorConfig as KnnRegressorConfig
from .model_based import ModelBasedConfig as ModelBasedConfig
from .paper_classification import PaperClassificationConfig as PaperClassificationConfig
from .paper_regression import PaperRegressionConfig as PaperRegressionConfig
from .unitac import UnitacConfig as UnitacConfig
