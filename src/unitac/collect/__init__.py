"""The guided collection: protocol, session (record, resume, redo), operator prompts."""

from .parallel import ParallelOptions as ParallelOptions
from .parallel import default_workers as default_workers
from .prompts import AutoOperator as AutoOperator
from .prompts import CollectionObserver as CollectionObserver
from .prompts import CollectionSummary as CollectionSummary
from .prompts import ObserverGroup as ObserverGroup
from .prompts import OperatorAction as OperatorAction
from .prompts import OperatorInput as OperatorInput
from .prompts import Progress as Progress
from .prompts import QueueOperator as QueueOperator
from .prompts import TerminalObserver as TerminalObserver
from .prompts import TerminalOperator as TerminalOperator
from .protocol import PAPER_PROTOCOLS as PAPER_PROTOCOLS
from .protocol import ProtocolSpec as ProtocolSpec
from .protocol import Recording as Recording
from .protocol import paper_protocol as paper_protocol
from .protocol import plan_recordings as plan_recordings
from .session import CollectionConfig as CollectionConfig
from .session import CollectionSession as CollectionSession
from .session import Recorder as Recorder
from .session import SimRecorder as SimRecorder
from .session import StreamRecorder as StreamRecorder
from .session import redo_keys as redo_keys
