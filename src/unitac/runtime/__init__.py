"""Live touch sensing: the fast per-frame estimator, filters, touch events, streaming loop."""

from .estimator import BatchEstimator as BatchEstimator
from .estimator import SensorStats as SensorStats
from .estimator import TouchSensor as TouchSensor
from .estimator import spec_from_bundle as spec_from_bundle
from .events import EventConfig as EventConfig
from .events import TouchEventDetector as TouchEventDetector
from .filters import EmaReset as EmaReset
from .filters import EmaWindow as EmaWindow
from .filters import NoFilter as NoFilter
from .filters import OneEuro as OneEuro
from .filters import parse_filter as parse_filter
from .loop import LoopSensor as LoopSensor
from .loop import LoopStats as LoopStats
from .loop import Subscriber as Subscriber
from .loop import TouchLoop as TouchLoop
from .network import NetworkSpec as NetworkSpec
from .projection import SurfaceTable as SurfaceTable
from .sensor_options import SensorOptions as SensorOptions
from .tare import Tare as Tare
