"""Common base of the analysis objects: construct with parameters, ``compute(...)`` fills the
results dictionary ``_r`` and returns ``self``, results are read through properties."""

from __future__ import annotations

from typing import Any, Optional


class Computed:
    """Holds the results of ``compute()``; reading one before it ran is an error."""

    _r: Optional[dict] = None

    def _get(self, key: str) -> Any:
        if self._r is None:
            raise RuntimeError(f"{type(self).__name__}: call compute() first")
        return self._r[key]
