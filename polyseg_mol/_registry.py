"""Named classes of one kind: the integration methods, the physics terms, the shear profiles.

Each kind's base class registers a subclass that sets ``name`` when the
class is defined (``__init_subclass__``), so a class defined outside the
package (a test, a notebook, a user's module) is found by name like the
package's own.  A class defined again under its name by the same module
and qualified name (a module imported again, a notebook cell run again)
replaces the old one; a different class under a taken name is refused.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping


class Registry(Mapping):
    """A read-only mapping ``name -> class`` in the order the classes were defined.

    Parameters
    ----------
    kind : str
        What the classes are, for messages (``"method"``, ``"shear profile"``).
    field : str
        The input that names one, for the message of an unknown name
        (``"method"``, ``"physics.shear"``).
    """

    def __init__(self, kind: str, field: str):
        self.kind, self.field = kind, field
        self._classes: dict[str, type] = {}

    def __getitem__(self, name) -> type:
        return self._classes[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._classes)

    def __len__(self) -> int:
        return len(self._classes)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self._classes)})"

    def add(self, cls) -> None:
        """Register ``cls`` under ``cls.name``.

        Raises
        ------
        ValueError
            If another class (another module or qualified name) has that name.
        """
        known = self._classes.get(cls.name)
        if known is not None and _origin(known) != _origin(cls):
            raise ValueError(f"{self.kind} {cls.name!r} is registered already by {'.'.join(_origin(known))}")
        self._classes[cls.name] = cls

    def lookup(self, name) -> type:
        """The class registered as ``name``; a ``ValueError`` naming :attr:`field` lists the valid names."""
        try:
            return self._classes[name]
        except (KeyError, TypeError):
            raise ValueError(f"{self.field}: unknown {self.kind} {name!r}; choose one of "
                             f"{', '.join(self._classes)}") from None

    def remove(self, name: str, *, protected: str | None = None) -> type:
        """Unregister ``name`` and return its class; a class of the package ``protected`` cannot be removed.

        Raises
        ------
        ValueError
            If ``name`` is not registered, or its class belongs to ``protected``.
        """
        cls = self.lookup(name)
        if protected is not None and cls.__module__.split(".")[0] == protected:
            raise ValueError(f"{self.kind} {name!r} is one of {protected}'s own {self.kind}s "
                             "and cannot be unregistered")
        return self._classes.pop(name)


def _origin(cls) -> tuple[str, str]:
    return cls.__module__, cls.__qualname__
