"""The service's settings: one pydantic BaseSettings, environment prefix ``GROUPMOOD_``."""

from __future__ import annotations

import secrets
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

LOOPBACK = {"127.0.0.1", "localhost", "::1"}


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="GROUPMOOD_", env_file=None, extra="ignore")

    #: the SQLite database, queue, uploads, key frames, API token and session secret (`serve --data`)
    data_dir: Path = Path("groupmood-data")
    #: any SQLAlchemy URL; empty = SQLite at DATA_DIR/groupmood.db
    database_url: str = ""
    #: empty = SqliteHuey at DATA_DIR/queue.db; or redis://host:port/db for RedisHuey
    queue_url: str = ""
    #: address the web server binds (`serve --host`); anything but loopback needs the API token
    host: str = "127.0.0.1"
    #: the web server's port (`serve --port`)
    port: int = 8000
    #: required for any bind other than loopback; generated and printed at first start if empty
    api_token: str = ""
    #: Origins the live websocket accepts (besides same-origin and clients sending none)
    allowed_origins: list[str] = Field(default_factory=list)
    #: largest upload, in MB: a bigger body is cut with 413 as soon as it passes this
    max_upload_mb: int = 2048
    #: a running job whose heartbeat is older than this is re-queued by the reaper
    stale_after_s: float = 60.0
    #: how often a worker beats (its job's heartbeat, and its live registration)
    heartbeat_s: float = 5.0
    #: how often the reaper looks for jobs whose worker is gone
    reaper_every_s: float = 60.0
    #: frames written to the database per transaction
    frame_batch: int = 200
    #: largest accepted websocket message (one JPEG frame)
    ws_max_message_bytes: int = 4 * 1024 * 1024
    #: frames waiting for an answer per live stream, at most: a client that sends past it is cut off
    ws_waiting_max: int = 512
    #: SIGTERM: how long a running job may take to finish before it is re-queued
    shutdown_grace_s: float = 20.0

    # -- self-healing and hostile input (docs/guides/access.md) --
    #: added to the worker's CPU niceness: the web process keeps answering while a job runs
    worker_nice: int = Field(10, ge=0, le=19)
    #: threads of the web process for the routes' blocking work (database reads, pictures). They
    #: share one GIL: 30 readers got 190 answers/s with 1-2 threads, 145 with 4 and 120 with 40
    #: (docs/benchmarks/hardening.md); 2 keeps one slow route (a report) from holding up the rest
    web_threads: int = Field(2, ge=1, le=64)
    #: quick reads (lists, a recording, its timeline and frames) on the event loop instead of a
    #: thread (app/api/routing.py); None: when the database is SQLite
    inline_reads: bool | None = None
    #: malloc arenas of the worker process (glibc; 0: its default of 8 per core): each live stream
    #: is a thread, and memory freed in a thread's own arena was kept after the stream ended
    worker_malloc_arenas: int = Field(2, ge=0, le=64)
    #: `serve` restarts a worker that died after this back-off, doubled at each death in a row
    worker_restart_min_s: float = Field(1.0, gt=0)
    #: the longest back-off between restarts of a worker that keeps dying
    worker_restart_max_s: float = Field(60.0, gt=0)
    #: a worker that stayed up this long is healthy again: the back-off starts over
    worker_stable_s: float = Field(60.0, gt=0)
    #: largest picture (width x height, in megapixels) of any frame, image or video, read from
    #: its header before it is decoded: a 20,000 x 20,000 PNG is refused, not decoded into 1.2 GB
    max_megapixels: float = Field(40.0, gt=0)
    #: an upload whose body stops arriving for this long is cut with 408 and its temp file removed
    body_timeout_s: float = Field(30.0, gt=0)
    #: an upload's whole body must arrive within this long (a body trickled a byte at a time is cut
    #: with 408, however short its gaps): 2 GB at 1.2 MB/s fits in the default
    upload_timeout_s: float = Field(1800.0, gt=0)
    #: a request's line and headers must arrive within this long of the connection (or of the
    #: previous response); a connection that sends nothing is closed after it
    header_timeout_s: float = Field(10.0, gt=0)
    #: open connections one client address may hold at once (HTTP and websockets); more get 503
    max_connections_per_client: int = Field(64, ge=1)
    #: a live stream must send its first message (the hello) within this long of connecting
    ws_hello_timeout_s: float = Field(10.0, gt=0)
    #: a live frame not read this many ms after it reached the worker is answered from its tracks
    #: (the reading goes on and feeds the frames after it); 0: each frame read waits for its reading
    live_answer_within_ms: float = Field(50.0, ge=0)
    #: a live stream that sends no frame for this long is ended (its recording is finished)
    ws_idle_timeout_s: float = Field(30.0, gt=0)
    #: live streams at once, on this web process; the next one is refused with a clear message
    max_live_streams: int = Field(16, ge=1)

    #: registered emotion models (``groupmood train --register NAME``); empty = DATA_DIR/models.
    #: Requests name models only by name: a bundled one or one registered here
    models_dir: Path | None = None

    @property
    def registry(self) -> Path:
        return self.models_dir or self.data_dir / "models"

    @property
    def max_pixels(self) -> int:
        return int(self.max_megapixels * 1_000_000)

    # ---- access and privacy (docs/guides/access.md and privacy.md) ----
    #: how long a browser stays logged in after /login
    session_hours: float = 12.0
    #: wrong tokens or cookies one client address may send per minute before it gets 429
    auth_failures_per_minute: int = 10
    #: addresses of the reverse proxies whose X-Forwarded-For / X-Forwarded-Proto are believed
    #: (e.g. ["127.0.0.1"] behind nginx on this machine); empty: none, the peer's address counts
    #: (else any client could pick its own address and escape the rate limit)
    trusted_proxies: list[str] = Field(default_factory=list)
    #: blur every detected face in the images the service stores or serves (key frames, frame
    #: images, the live view); the CLI's --blur-faces does the same for its files
    blur_faces: bool = False
    #: delete an uploaded video once it is analysed (its results and key frames stay)
    delete_uploads: bool = False
    #: recordings older than this many days are deleted, files and rows; 0 keeps them forever
    retention_days: float = 0.0
    #: how often the worker looks for recordings past their retention
    retention_every_s: float = 3600.0

    # ---- several machines (docs/guides/deployment.md) ----
    #: uploads and key frames; a folder every web and worker process mounts at the same path
    #: (NFS, a shared volume). Empty = DATA_DIR
    media_dir: Path | None = None
    #: Huey's queue name (Redis key prefix): one Redis can serve several groupmood installations
    queue_name: str = "groupmood"
    #: the worker's live-stream listener: address to bind, and port (0 = any free port)
    live_host: str = "127.0.0.1"
    live_port: int = 0
    #: the host name web processes use to reach this worker's listener; empty = LIVE_HOST
    #: (or this machine's name when LIVE_HOST is 0.0.0.0)
    live_advertise: str = ""
    #: shared secret between web and worker processes for the live stream; empty = a key file
    #: DATA_DIR/live.key made by the first worker (works only when they share DATA_DIR)
    live_secret: str = ""
    #: a worker whose registration heartbeat is older than this gets no new live streams
    worker_stale_s: float = 15.0

    @property
    def db_url(self) -> str:
        return self.database_url or f"sqlite:///{(self.data_dir / 'groupmood.db').resolve()}"

    @property
    def media(self) -> Path:
        return self.media_dir or self.data_dir

    @property
    def uploads_dir(self) -> Path:
        return self.media / "uploads"

    @property
    def keyframes_dir(self) -> Path:
        return self.media / "keyframes"

    @property
    def requires_token(self) -> bool:
        return self.host not in LOOPBACK

    @property
    def token_mode(self) -> bool:
        """Every route wants the token (or a login cookie): a non-loopback bind, or a token set."""
        return self.requires_token or bool(self.api_token)

    @property
    def session_secret_path(self) -> Path:
        return self.data_dir / "session_secret"

    def ensure_token(self) -> str | None:
        """For a non-loopback bind: the token, created and stored under the data dir if unset.

        Returns a newly generated token (to print once), else None.
        """
        if not self.requires_token or self.api_token:
            return None
        path = self.data_dir / "api_token"
        if path.exists():
            self.api_token = path.read_text().strip()
            return None
        self.api_token = secrets.token_urlsafe(32)
        self.data_dir.mkdir(parents=True, exist_ok=True)
        path.write_text(self.api_token + "\n")
        path.chmod(0o600)
        return self.api_token
