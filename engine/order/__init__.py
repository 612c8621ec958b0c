"""Ordering ready parts: tie-breaks, short tours, a whole scene planned offline."""
