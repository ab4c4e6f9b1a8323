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


def test_unknown_variable_names_the_closest_setting(monkeypatch):
    monkeypatch.setenv("RESCHED_BUGDET_S", "3")
    with pytest.raises(SettingsError, match="RESCHED_BUGDET_S: not a setting; did you mean RESCHED_BUDGET_S"):
        load_settings()


def test_variables_that_are_not_settings_are_allowed(monkeypatch):
    for name in ("RESCHED_IMAGE", "RESCHED_PUBLISH", "RESCHED_PG_BINDIR", "RESCHED_TEST_POSTGRES_URL"):
        monkeypatch.setenv(name, "x")
    assert load_settings().horizon == 40


@pytest.mark.parametrize("key", ["change-me", "short-key-15char"[:15]])
def test_weak_api_key_is_refused(monkeypatch, key):
    monkeypatch.setenv("RESCHED_API_KEY", key)
    with pytest.raises(SettingsError, match="RESCHED_API_KEY: bad value"):
        load_settings()


def test_placeholder_is_the_one_of_env_example():
    from service.settings import API_KEY_PLACEHOLDER, REPO

    assert f"RESCHED_API_KEY={API_KEY_PLACEHOLDER}\n" in (REPO / ".env.example").read_text()


def test_a_strong_key_and_protected_reads_by_default(monkeypatch):
    monkeypatch.setenv("RESCHED_API_KEY", "k" * 16)
    s = load_settings()
    assert s.api_key.get_secret_value() == "k" * 16 and s.protect_reads
