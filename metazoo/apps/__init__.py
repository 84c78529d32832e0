"""Applications built on metazoo's kernel: ``tune``, ``bench``, ``report`` and the plugin testing kit.

The kernel (``metazoo.interfaces``, ``hookspecs``, ``registry``, ``config``, ``history``, ``envs``, ``train``,
``evaluate`` and the modules they use) never imports this package; each application uses the kernel only
through its public modules, as a third-party tool would.
"""
