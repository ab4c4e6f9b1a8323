import pytest

from service.settings import SettingsError, load_settings


def test_bad_variable_is_named(monkeypatch):
    monkeypatch.setenv("RESCHED_HORIZON", "many")
    with pytest.raises(SettingsError, match="RESCHED_HORIZON: bad value 'many'"):
        load_settings()


def test_cross_setting_rule_names_both(monkeypatch):
    monkeypatch.setenv("RESCHED_BUDGET_S", "1")
    with pytest.raises(SettingsError, match="RESCHED_MILP_FALLBACK_S .* RESCHED_BUDGET_S"):
        load_settings()


def test_database_url_aliases(monkeypatch, tmp_path):
    monkeypatch.delenv("RESCHED_DATABASE_URL", raising=False)
    monkeypatch.setenv("DATABASE_URL", "postgresql+psycopg://u@h/db")
    assert load_settings().url == "postgresql+psycopg://u@h/db"
    monkeypatch.delenv("DATABASE_URL")
    assert load_settings(data_dir=tmp_path).url == f"sqlite:///{tmp_path.as_posix()}/resched.sqlite"
