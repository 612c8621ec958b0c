"""Actions from templates: the factory, the roles of actions, the space they sweep, travel times."""
