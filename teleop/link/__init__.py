"""The master<->slave link over UDP (DESIGN.md section 7): packets, tags, the session (sequence, replay
window, statistics), the non-blocking endpoint, the graded reaction to loss and the link's config."""

from teleop.link.auth import Tagger, load_key
from teleop.link.endpoint import LinkEndpoint
from teleop.link.freshness import DAMPING, HOLDING, LOST, OK, LinkFreshness, LossPolicy
from teleop.link.packets import COMMAND_SIZE, FEEDBACK_SIZE, TYPE_COMMAND, TYPE_FEEDBACK, Command, Feedback, Packet
from teleop.link.session import LinkSession
from teleop.link.stats import LinkStats

__all__ = ["COMMAND_SIZE", "DAMPING", "FEEDBACK_SIZE", "HOLDING", "LOST", "OK", "TYPE_COMMAND", "TYPE_FEEDBACK",
           "Command", "Feedback", "LinkEndpoint", "LinkFreshness", "LinkSession", "LinkStats", "LossPolicy", "Packet",
           "Tagger", "load_key"]
