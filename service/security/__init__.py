"""Credentials of the robot link: a certificate authority, per-node certificates
(:mod:`.certs`) and the matching Zenoh configurations with access control (:mod:`.zenoh_acl`).
Pure Python with ``cryptography``; nothing here opens a Zenoh session."""
