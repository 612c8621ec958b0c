"""The part graph: class-level rules compiled to edge generators, the live graph and its ready set."""
