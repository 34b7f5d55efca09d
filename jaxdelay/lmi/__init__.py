"""The paper's LMI conditions (backend-neutral, :mod:`.conditions`) and the cvxpy problems built on
them (:mod:`.analysis`, the only modules of jaxdelay besides synthesis that import cvxpy)."""
