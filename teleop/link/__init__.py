"""The master<->slave link over UDP (DESIGN.md section 7): packets, tags, the session (sequence, replay
window, statistics), the non-blocking endpoint and the link's config (the graded reaction to loss is each side's core's:
teleop.controllers.link_loss)."""

from teleop.link.auth import Tagger, load_key
from teleop.link.endpoint import LinkEndpoint
from teleop.link.packets import COMMAND_SIZE, FEEDBACK_SIZE, TYPE_COMMAND, TYPE_FEEDBACK, Command, Feedback, Packet
from teleop.link.session import LinkSession
from teleop.link.stats import LinkStats

__all__ = ["COMMAND_SIZE", "FEEDBACK_SIZE", "TYPE_COMMAND", "TYPE_FEEDBACK", "Command", "Feedback", "LinkEndpoint",
           "LinkSession", "LinkStats", "Packet", "Tagger", "load_key"]
