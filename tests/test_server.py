"""The temporary Prefect server of ``crustflow process --prefect`` (flows/server.py)."""
import sqlite3
import urllib.request


def test_the_temporary_server_starts_beside_a_prefect_home_that_another_version_migrated(tmp_path, monkeypatch):
    from flows.server import temporary_server

    # the user's Prefect home holds a database whose alembic revision this Prefect does not know: a server on
    # that database exits at start-up ("Can't locate revision"); the run's own server must not use it
    home = tmp_path / "prefect-home"
    home.mkdir()
    with sqlite3.connect(home / "prefect.db") as db:
        db.execute("CREATE TABLE alembic_version (version_num VARCHAR(32) NOT NULL PRIMARY KEY)")
        db.execute("INSERT INTO alembic_version VALUES ('80b8c25269b8')")
    monkeypatch.setenv("PREFECT_HOME", str(home))
    monkeypatch.delenv("PREFECT_API_DATABASE_CONNECTION_URL", raising=False)
    with temporary_server(120.0) as api_url:
        with urllib.request.urlopen(f"{api_url}/health", timeout=10) as answer:
            assert answer.status == 200
    with sqlite3.connect(home / "prefect.db") as db:                    # the user's database is left as it was
        assert db.execute("SELECT version_num FROM alembic_version").fetchall() == [("80b8c25269b8",)]
