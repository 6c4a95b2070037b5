"""Planning: push paths (OMPL), action sampling, costs, lower bound and the planners."""
