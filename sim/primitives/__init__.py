"""How the primitives act on the world: a handler per primitive, by family (moves, screws,
handling), and the table ``dispatch`` runs an action's steps through."""
