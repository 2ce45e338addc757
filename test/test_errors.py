"""The package's exceptions share one base class, so a caller can catch all of them at once."""

import importlib
import inspect
import pkgutil

import pytest

import cob_icm_controller
from cob_icm_controller.errors import BagError, CliError, CobIcmError, ConfigError


def _public_exceptions():
    """Yield (module name, class) for every public exception class the package defines."""
    for info in pkgutil.walk_packages(cob_icm_controller.__path__, 'cob_icm_controller.'):
        if info.name.endswith('.__main__'):      # runs the command line when imported
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if (inspect.isclass(obj) and issubclass(obj, BaseException)
                    and obj.__module__ == info.name and not name.startswith('_')):
                yield info.name, obj


def test_every_public_exception_derives_from_the_package_base():
    found = list(_public_exceptions())
    assert len(found) >= 8, found
    strays = [f'{module}.{cls.__name__}' for module, cls in found
              if not issubclass(cls, CobIcmError)]
    assert not strays, f'exceptions outside CobIcmError: {strays}'


def test_the_subclasses_stay_the_builtins_callers_catch():
    assert issubclass(ConfigError, ValueError)
    assert issubclass(BagError, ValueError)
    assert not issubclass(CliError, ValueError)


def test_the_modules_raise_the_shared_classes():
    from cob_icm_controller.bag import schema
    from cob_icm_controller.core import base
    assert base.ConfigError is ConfigError
    assert schema.BagError is BagError
    with pytest.raises(CobIcmError):
        schema.canonical_type_name('not a type name')


def test_a_bag_error_is_one_line():
    assert str(BagError('a\n  b\tc')) == 'a b c'
