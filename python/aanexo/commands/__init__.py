"""The commands of ``aanexo``, one module a group, each with ``register(subparsers)``.

A command only wires: it reads its arguments, calls the package and says what came out.
:mod:`aanexo.cli` builds the parser from these modules and turns an
:class:`~aanexo.errors.AanexoError` into one line on stderr and exit status 2.
"""
