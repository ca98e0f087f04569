"""amb_common.profiles.profile_directory: the one declared look-up of the shipped profiles (ament index resource
``amb_profiles``, else the same declaration in the source tree; $AMB_PROFILE_DIR first), never a named package."""
import os
from pathlib import Path

import pytest

from amb_common import profiles
from amb_common.profiles import ProfileError, profile_directory

SRC = Path(__file__).resolve().parents[2]


def _prefix(root: Path, packages) -> Path:
    index = root / 'share' / 'ament_index' / 'resource_index' / 'amb_profiles'
    index.mkdir(parents=True)
    for package in packages:
        (index / package).write_text('rigs\n')
        (root / 'share' / package / 'rigs').mkdir(parents=True)
        (root / 'share' / package / 'rigs' / 'r.yaml').write_text('{}\n')
    return root


def test_the_environment_variable_comes_first(tmp_path, monkeypatch):
    monkeypatch.setenv(profiles.PROFILE_DIR_ENV, str(tmp_path))
    assert profile_directory() == str(tmp_path)


def test_the_one_installed_declaration_names_the_directory(tmp_path, monkeypatch):
    monkeypatch.delenv(profiles.PROFILE_DIR_ENV, raising=False)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(_prefix(tmp_path, ['rig_pkg'])))
    assert profile_directory() == str(tmp_path / 'share' / 'rig_pkg' / 'rigs')


def test_two_declarations_are_refused_naming_both(tmp_path, monkeypatch):
    monkeypatch.delenv(profiles.PROFILE_DIR_ENV, raising=False)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(_prefix(tmp_path, ['one_pkg', 'two_pkg'])))
    with pytest.raises(ProfileError, match=r"packages \['one_pkg', 'two_pkg'\] declare the profile directory"):
        profile_directory()


def test_without_an_install_space_the_source_tree_declaration_is_read(tmp_path, monkeypatch):
    monkeypatch.delenv(profiles.PROFILE_DIR_ENV, raising=False)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))          # an index with no amb_profiles resource
    declared = sorted(SRC.glob('*/resource/amb_profiles/*'))
    assert [p.name for p in declared] == ['amb_plant']
    expected = declared[0].parents[2] / declared[0].read_text().strip()
    assert profile_directory() == str(expected)
    assert os.path.isfile(os.path.join(profile_directory(), 'thesis_rig.yaml'))
