"""Who may use the cluster a campaign connects to (`hydroarm sweep --scheduler`): a Dask
scheduler runs whatever any client that reaches it submits, so one on plain `tcp://` that is
reachable from another machine runs anyone's code. On `tls://` the scheduler and its workers
accept only a peer whose certificate their CA signed, and the client needs such a certificate
too (see docs/campaigns.md, "A cluster that lets no one else in").

The client's certificates come from --tls-ca-file, --tls-cert and --tls-key, else from Dask's
own configuration (distributed.comm.tls.ca-file, .client.cert, .client.key; in the environment
DASK_DISTRIBUTED__COMM__TLS__CA_FILE, DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT and
DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY). The connection is tried once, with a timeout, before
the campaign's Client is made, so that a refusal is one line (CampaignError) rather than a
traceback or a wait.
"""
import asyncio
import ipaddress
import logging
import socket
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from orchestrator.campaigns.sampling import CampaignError

CONNECT_TIMEOUT_S = 10.0
ENCRYPTED_SCHEMES = ("tls", "wss")
PLAIN_SCHEMES = ("tcp", "ws")
CONFIG_HINT = ("give --tls-ca-file, --tls-cert and --tls-key, or set Dask's configuration "
               "(DASK_DISTRIBUTED__COMM__TLS__CA_FILE, DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT, "
               "DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY)")


def scheme_and_host(address: str) -> tuple:
    """('tcp', host) of a scheduler address (Dask's default scheme: tcp)."""
    from distributed.comm import parse_address, parse_host_port

    scheme, location = parse_address(address)
    try:
        host, _ = parse_host_port(location)
    except ValueError:
        host = location
    return scheme, host


def is_loopback(host: str) -> bool:
    """True if every address the host name resolves to is a loopback one (127.0.0.0/8, ::1);
    a name that does not resolve is not."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        pass
    try:
        found = {info[4][0] for info in socket.getaddrinfo(host, None)}
    except OSError:
        return False
    return bool(found) and all(ipaddress.ip_address(a.split("%")[0]).is_loopback for a in found)


def plain_exposure(address: str) -> str | None:
    """The warning for a scheduler on a plain (unencrypted, unauthenticated) connection that is
    not on this machine's loopback; None when there is nothing to warn about."""
    scheme, host = scheme_and_host(address)
    if scheme not in PLAIN_SCHEMES or is_loopback(host):
        return None
    return (f"--scheduler {address}: plain {scheme}:// to {host}, which is not a loopback address: the scheduler "
            "runs whatever any client that reaches it submits, and nothing it sends is encrypted; "
            "use a tls:// cluster (docs/campaigns.md)")


def client_security(address: str, ca_file=None, cert=None, key=None):
    """The distributed.Security of the campaign's client for `address`, or None for a plain
    scheduler. CampaignError, in one line, when the certificates are missing or unreadable, or
    given for a scheduler that is not on TLS."""
    given = {"--tls-ca-file": ca_file, "--tls-cert": cert, "--tls-key": key}
    given = {option: Path(value) for option, value in given.items() if value}
    if not address:
        if given:
            raise CampaignError(f"{', '.join(given)}: apply to --scheduler tls://...; the LocalCluster is on this machine only")
        return None
    scheme, _ = scheme_and_host(address)
    if scheme not in ENCRYPTED_SCHEMES:
        if given:
            raise CampaignError(f"{', '.join(given)} given, but --scheduler {address} is not on TLS: use tls://")
        return None
    for option, path in given.items():
        if not path.is_file():
            raise CampaignError(f"{option} {path}: no such file")
    from distributed.security import Security

    fields = {"--tls-ca-file": "tls_ca_file", "--tls-cert": "tls_client_cert", "--tls-key": "tls_client_key"}
    # only those given: a field passed (even as None) replaces Dask's configuration's
    security = Security(require_encryption=True, **{fields[option]: str(path) for option, path in given.items()})
    if not (security.tls_ca_file and security.tls_client_cert):
        missing = [name for name, value in (("CA file", security.tls_ca_file),
                                            ("client certificate", security.tls_client_cert)) if not value]
        raise CampaignError(f"--scheduler {address} is on TLS and the client has no {' and no '.join(missing)}: "
                            + CONFIG_HINT)
    try:
        security.get_connection_args("client")  # loads them: a wrong key or file fails here
    except (OSError, ValueError) as error:
        raise CampaignError(f"--scheduler {address}: the client's TLS certificates cannot be used ({error})") from None
    return security


def check_connection(address: str, security, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Connect to the scheduler once and close: CampaignError in one line if it cannot be
    reached, refuses the client's certificate or offers one the client's CA did not sign."""
    from distributed.comm import connect

    args = security.get_connection_args("client") if security is not None else {}

    async def probe():
        comm = await connect(address, timeout=timeout_s, **args)
        await comm.close()

    async def probe_within_timeout():  # connect's timeout does not cover Dask's handshake after it
        try:
            await asyncio.wait_for(probe(), timeout_s)
        except asyncio.TimeoutError:
            raise TimeoutError(f"no answer within {timeout_s:g} s") from None

    quiet = logging.getLogger("distributed.comm")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # its own retry messages; the one line below says it
    try:  # in a thread of its own: the caller may be inside an event loop (a notebook)
        with ThreadPoolExecutor(1) as pool:
            pool.submit(asyncio.run, probe_within_timeout()).result()
    except (OSError, TimeoutError, ValueError, TypeError) as error:
        tls = scheme_and_host(address)[0] in ENCRYPTED_SCHEMES
        why = str(error) or type(error).__name__
        hint = (": the scheduler and the client must hold certificates signed by one CA, the client's given by "
                "--tls-ca-file, --tls-cert, --tls-key or Dask's configuration") if tls and not isinstance(error, TimeoutError) else ""
        raise CampaignError(f"--scheduler {address}: cannot connect ({why}){hint}") from None
    finally:
        quiet.setLevel(level)
