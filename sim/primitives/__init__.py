"""How the primitives act on the world: a handler per primitive, by family (moves, screws,
handling, adhesive), and the table ``dispatch`` runs an action's steps through.

Every handler takes ``(world, arm, run, step)``: the world it acts on, the arm whose action it is,
the action's ``Running`` record (its sim-time cursor, the coarse offset, what the bit or cup holds,
shared by the action's steps) and the resolved step (its pose and ``params``; each handler's
docstring names those it reads). It is a generator the world steps once a tick; it returns None, or
the failure that ends the action."""
